//! `hil-bench config`: the effective configuration (embedded default, --config, --set) as TOML.

use super::shared::ConfigArgs;

/// What `config` checks: the configuration itself.
pub fn prepare(args: &ConfigArgs) -> Result<hil_core::Config, crate::exit::UsageError> {
    args.load(&[])
}

pub fn run(args: &ConfigArgs) -> anyhow::Result<()> {
    print!("{}", prepare(args)?.to_toml_string());
    Ok(())
}
