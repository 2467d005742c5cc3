//! `--set table.key=value` arguments: each line of the input is one argument, applied to the
//! default configuration. Accepted or refused by name, never a panic; what is accepted validates.
#![no_main]

use hil_core::config::Config;
use libfuzzer_sys::fuzz_target;
use std::sync::LazyLock;

static DEFAULT: LazyLock<Config> = LazyLock::new(Config::default);

fuzz_target!(|input: &[u8]| {
    let Ok(text) = std::str::from_utf8(input) else { return };
    let sets: Vec<String> = text.lines().map(str::to_string).collect();
    match DEFAULT.with_sets(&sets) {
        Ok(config) => config.validate().expect("an accepted configuration validates"),
        Err(e) => {
            let message = e.to_string();
            assert!(
                sets.iter().any(|arg| arg.split_once('=').is_none_or(|(key, _)| message.contains(key.trim()))),
                "the error names no argument's key: {message}"
            );
        }
    }
});
