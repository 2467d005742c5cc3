//! `hil-bench config`: the effective configuration (embedded default, --config, --set) as TOML a
//! person can keep and edit (the keys that follow `mpc.dt_s` as comments).

use super::shared::ConfigArgs;

/// What `config` checks: the configuration itself; with the keys its file and sets gave.
pub fn prepare(args: &ConfigArgs) -> Result<(hil_core::Config, hil_core::config::SetKeys), crate::exit::UsageError> {
    Ok(hil_core::Config::load_noting_keys(args.config.as_deref(), &args.sets)?)
}

pub fn run(args: &ConfigArgs) -> anyhow::Result<()> {
    // Keys that follow mpc.dt_s and nobody gave are written as comments: a saved file keeps
    // following the period; a key given (even at the value it would follow to) stays a key.
    let (config, set_keys) = prepare(args)?;
    crate::output::print(&config.to_editable_toml_string(&set_keys));
    Ok(())
}
