//! Configuration files: any text is accepted as a valid configuration or refused with an error
//! naming what is wrong; never a panic. What is accepted validates, and survives a round trip
//! through its own TOML unchanged.
#![no_main]

use hil_core::config::Config;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let Ok(text) = std::str::from_utf8(input) else { return };
    match Config::from_toml_str(text) {
        Ok(config) => {
            config.validate().expect("an accepted configuration validates");
            let again = Config::from_toml_str(&config.to_toml_string()).expect("its own TOML is accepted");
            assert_eq!(again, config);
        }
        Err(e) => assert!(!e.to_string().is_empty()),
    }
});
