//! `hil-bench config`: the effective configuration (embedded default, --config, --set) as TOML a
//! person can keep and edit (the keys that follow `mpc.dt_s` as comments).

use super::shared::ConfigArgs;

/// What `config` checks: the configuration itself.
pub fn prepare(args: &ConfigArgs) -> Result<hil_core::Config, crate::exit::UsageError> {
    args.load(&[])
}

pub fn run(args: &ConfigArgs) -> anyhow::Result<()> {
    // Keys that follow mpc.dt_s are written as comments: a saved file keeps following the period.
    crate::output::print(&prepare(args)?.to_editable_toml_string());
    Ok(())
}
