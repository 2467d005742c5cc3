//! `--fault SPEC`: any text parses or is refused with an error quoting it; never a panic. What
//! parses prints in canonical form, and that form parses back to the same fault.
#![no_main]

use hil_core::fault::Fault;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let Ok(spec) = std::str::from_utf8(input) else { return };
    match spec.parse::<Fault>() {
        Ok(fault) => {
            let canonical = fault.to_string();
            let again: Fault = canonical.parse().unwrap_or_else(|e| panic!("{spec:?} printed as {canonical:?}: {e}"));
            // Compared as text: a NaN force is a fault too, and NaN != NaN.
            assert_eq!(again.to_string(), canonical, "{spec:?} printed as {canonical:?}");
        }
        Err(e) => assert_eq!(e.spec, spec),
    }
});
