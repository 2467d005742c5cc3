//! Every configuration that validates runs: the plant and the MPC are built and stepped, for
//! random plants, horizons, periods, limits and weights, and either the force is finite or the
//! configuration was refused with a named error (a horizon the MPC cannot be built for names
//! `mpc.np`, `mpc.nc` and `mpc.dt_s`; LQR weights that cannot stabilize name `controller.lqr_q`
//! and `controller.lqr_r`). Never a panic.

use controller_proc::{HorizonError, Lqr, Mpc, MpcError};
use hil_core::Config;
use plant_proc::Plant;
use proptest::prelude::*;

/// Builds and runs a few closed-loop steps; Err for a clean refusal.
fn build_and_step(config: &Config) -> Result<(), HorizonError> {
    let mut plant = Plant::new(&config.plant);
    let mut mpc = Mpc::new(&config.plant, &config.mpc).map_err(|e| *e)?;
    for _ in 0..3 {
        match mpc.step(&plant.state()) {
            Ok(step) => {
                assert!(step.force_n.is_finite() && step.force_n.abs() <= config.mpc.u_max_n, "{step:?}");
                plant.step(step.force_n, config.mpc.dt_s);
            }
            // A state that left the floats is refused by the controller, not used.
            Err(MpcError::NonFiniteState { .. }) => return Ok(()),
            Err(e) => panic!("{e}"),
        }
    }
    Ok(())
}

fn refusal_names_the_horizon(e: &HorizonError) -> bool {
    let text = e.to_string();
    ["mpc.np", "mpc.nc", "mpc.dt_s"].iter().all(|key| text.contains(key))
}

#[test]
fn the_long_horizons_of_the_issue_are_refused_by_name_or_run() {
    for sets in [&["mpc.np=60"][..], &["mpc.np=100", "mpc.nc=50"], &["mpc.np=5000"], &["mpc.np=43"]] {
        let config = Config::load(None, &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap();
        match build_and_step(&config) {
            Ok(()) => assert_eq!(sets, ["mpc.np=43"], "{sets:?} built"),
            Err(e) => assert!(refusal_names_the_horizon(&e), "{sets:?}: {e}"),
        }
    }
}

/// The case CI's proptest found: 65 moves (past the 64 up to which the horizon check took all the
/// eigenvalues) with a Hessian of condition ~2e17, which the check let through on the ratio of
/// its Cholesky diagonal and whose factorization in the MPC then failed, a panic.
#[test]
fn a_long_control_horizon_singular_in_all_but_name_is_refused_by_name() {
    let sets = [
        "plant.cart_mass_kg=0.010471285480508996",
        "plant.pole_mass_kg=0.103094679592581",
        "plant.half_length_m=1.8073113697348655",
        "plant.mu=0",
        "plant.cart_viscous_ns_per_m=0",
        "plant.hinge_damping_nms_per_rad=0",
        "mpc.np=108",
        "mpc.nc=65",
        "mpc.dt_s=0.02693590997743102",
        "mpc.w_y=95.21820939480556",
        "mpc.w_theta=92.92096024202509",
        "mpc.w_du=9.025245328687212e-7",
        "mpc.output_constraints=drop",
    ];
    let config = Config::load(None, &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap();
    let e = build_and_step(&config).expect_err("a Hessian of condition ~2e17 built");
    assert!(refusal_names_the_horizon(&e), "{e}");
    assert!(e.condition.is_none_or(|c| c > controller_proc::horizon::MAX_CONDITION), "{e:?}");
}

fn log_uniform(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    (lo.ln()..hi.ln()).prop_map(f64::exp)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn any_valid_configuration_builds_and_steps_or_is_refused_by_name(
        masses in (log_uniform(1e-2, 1e2), log_uniform(1e-3, 1e2)),
        half_length_m in log_uniform(1e-2, 10.0),
        mu in 0.0..1.0f64,
        damping in (0.0..100.0f64, 0.0..1.0f64),
        model in prop_oneof![Just("lagrange"), Just("paper")],
        (np, nc) in (1usize..120).prop_flat_map(|np| (Just(np), 1..=np)),
        dt_s in log_uniform(1e-4, 1.0),
        limits in (log_uniform(1e-2, 1e4), log_uniform(1e-2, 1e4), log_uniform(1e-2, 10.0), 0.01..std::f64::consts::PI),
        weights in (0.0..100.0f64, 0.0..100.0f64, log_uniform(1e-8, 1e4), log_uniform(1e-2, 1e8)),
        policy in prop_oneof![Just("drop"), Just("soft"), Just("off")],
        x0 in proptest::array::uniform4(-1.0..1.0f64),
    ) {
        let sets = vec![
            format!("plant.cart_mass_kg={:?}", masses.0),
            format!("plant.pole_mass_kg={:?}", masses.1),
            format!("plant.half_length_m={half_length_m:?}"),
            format!("plant.mu={mu:?}"),
            format!("plant.cart_viscous_ns_per_m={:?}", damping.0),
            format!("plant.hinge_damping_nms_per_rad={:?}", damping.1),
            format!("plant.model={model}"),
            format!("plant.x0=[{:?}, {:?}, {:?}, {:?}]", x0[0], x0[1], x0[2], x0[3]),
            format!("mpc.np={np}"),
            format!("mpc.nc={nc}"),
            format!("mpc.dt_s={dt_s:?}"),
            format!("mpc.u_max_n={:?}", limits.0),
            format!("mpc.du_max_n={:?}", limits.1),
            format!("mpc.y_max_m={:?}", limits.2),
            format!("mpc.theta_max_rad={:?}", limits.3),
            format!("mpc.w_y={:?}", weights.0),
            format!("mpc.w_theta={:?}", weights.1),
            format!("mpc.w_du={:?}", weights.2),
            format!("mpc.slack_weight={:?}", weights.3),
            format!("mpc.output_constraints={policy}"),
            "run.duration_s=0.5".to_string(),
        ];
        // What fails validation is bad_input.rs's to judge; here, what passes must run.
        if let Ok(config) = Config::load(None, &sets)
            && let Err(e) = build_and_step(&config)
        {
            prop_assert!(refusal_names_the_horizon(&e), "{sets:?}: {e}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn any_valid_lqr_configuration_builds_a_stabilizing_gain_or_is_refused_by_name(
        masses in (log_uniform(1e-2, 1e2), log_uniform(1e-3, 1e2)),
        half_length_m in log_uniform(1e-2, 10.0),
        damping in (0.0..100.0f64, 0.0..1.0f64),
        dt_s in log_uniform(1e-4, 1.0),
        q in proptest::array::uniform4(prop_oneof![Just(0.0), log_uniform(1e-6, 1e6)]),
        r in log_uniform(1e-8, 1e8),
        x0 in proptest::array::uniform4(-1.0..1.0f64),
    ) {
        let sets = vec![
            format!("plant.cart_mass_kg={:?}", masses.0),
            format!("plant.pole_mass_kg={:?}", masses.1),
            format!("plant.half_length_m={half_length_m:?}"),
            format!("plant.cart_viscous_ns_per_m={:?}", damping.0),
            format!("plant.hinge_damping_nms_per_rad={:?}", damping.1),
            format!("mpc.dt_s={dt_s:?}"),
            format!("controller.lqr_q=[{:?}, {:?}, {:?}, {:?}]", q[0], q[1], q[2], q[3]),
            format!("controller.lqr_r={r:?}"),
            "controller.kind=lqr".to_string(),
        ];
        if let Ok(config) = Config::load(None, &sets) {
            match Lqr::new(&config.plant, &config.controller, config.mpc.dt_s, config.mpc.u_max_n) {
                Ok(lqr) => {
                    prop_assert!(lqr.gain().iter().all(|k| k.is_finite()), "{sets:?}: K {:?}", lqr.gain());
                    let u = lqr.force_n(&x0);
                    prop_assert!(u.is_finite() && u.abs() <= config.mpc.u_max_n, "{sets:?}: u {u}");
                }
                Err(e) => {
                    let text = e.to_string();
                    prop_assert!(text.contains("controller.lqr_q") && text.contains("controller.lqr_r"), "{sets:?}: {text}");
                }
            }
        }
    }
}
