//! Every configuration that validates runs: any text that is accepted as a configuration builds
//! the plant and the MPC and steps the closed loop, with finite forces within the limit, or the
//! MPC refuses its horizon with an error naming mpc.np, mpc.nc and mpc.dt_s; never a panic.
#![no_main]

use controller_proc::{Mpc, MpcError, horizon};
use hil_core::config::Config;
use libfuzzer_sys::fuzz_target;
use plant_proc::Plant;

fuzz_target!(|input: &[u8]| {
    let Ok(text) = std::str::from_utf8(input) else { return };
    let Ok(config) = Config::from_toml_str(text) else { return };
    let refused = |e: &controller_proc::HorizonError| {
        let text = e.to_string();
        assert!(["mpc.np", "mpc.nc", "mpc.dt_s"].iter().all(|k| text.contains(k)), "{text}");
    };
    // Start-up grows as nc³ and as np nc (the QP's rows): a larger controller is only checked
    // (the refusal is what a user of it would meet first), so that the fuzzer keeps its pace.
    if config.mpc.nc > 64 || config.mpc.np * config.mpc.nc > 20_000 {
        if let Err(e) = horizon::check(&config.plant, &config.mpc) {
            refused(&e);
        }
        return;
    }
    let mut plant = Plant::new(&config.plant);
    let mut mpc = match Mpc::new(&config.plant, &config.mpc) {
        Ok(mpc) => mpc,
        Err(e) => return refused(&e),
    };
    for _ in 0..3 {
        match mpc.step(&plant.state()) {
            Ok(step) => {
                assert!(step.force_n.is_finite() && step.force_n.abs() <= config.mpc.u_max_n, "{step:?}");
                plant.step(step.force_n, config.mpc.dt_s);
            }
            Err(MpcError::NonFiniteState { .. }) => return,
            Err(e) => panic!("{e}"),
        }
    }
});
