//! Shared helpers for the integration tests in `tests/tests/`, which exercise the plant, the
//! controller and the bench together.

use hil_core::Config;

/// The embedded default with `table.key=value` overrides, as `--set` would apply them.
pub fn config_with(sets: &[&str]) -> Config {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Config::load(None, &sets).unwrap_or_else(|e| panic!("{sets:?}: {e}"))
}
