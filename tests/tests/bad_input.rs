//! Bad input everywhere it enters: every configuration key with a value of the wrong type and
//! one out of its range (the error names the key, the value and what is allowed), random
//! configuration text and `--set` arguments (never a panic, always a named error or a valid
//! configuration), and a process of another build whose message layout differs (refused when
//! it opens the run's services, never misread).

use hil_core::ipc::{self, Access, RunServices};
use hil_core::{Config, ConfigError};
use iceoryx2::prelude::*;
use proptest::prelude::*;

fn set(arg: &str) -> Result<Config, ConfigError> {
    Config::load(None, &[arg.to_string()])
}

/// Every key of the embedded default, as `table.key`, with its default value.
fn every_key() -> Vec<(String, toml::Value)> {
    let table: toml::Table = Config::load(None, &[]).unwrap().to_toml_string().parse().unwrap();
    let mut keys = Vec::new();
    for (section, values) in table {
        for (key, value) in values.as_table().unwrap() {
            keys.push((format!("{section}.{key}"), value.clone()));
        }
    }
    keys
}

/// One value per key outside what it allows (with the rest of the default as it is).
const OUT_OF_RANGE: &[(&str, &str)] = &[
    ("plant.model", "\"hamilton\""),
    ("plant.cart_mass_kg", "0"),
    ("plant.pole_mass_kg", "-0.49"),
    ("plant.half_length_m", "0"),
    ("plant.gravity_mps2", "-9.8"),
    ("plant.mu", "-0.05"),
    ("plant.cart_viscous_ns_per_m", "-1"),
    ("plant.hinge_damping_nms_per_rad", "-1"),
    ("plant.v0_mps", "-1"),
    ("plant.vc_mps", "0"),
    ("plant.x0", "[0.0, 0.0, nan, 0.0]"),
    ("plant.rail_half_length_m", "-1"),
    ("plant.integrator_rtol", "0"),
    ("plant.integrator_atol", "-1e-10"),
    ("mpc.np", "0"),
    ("mpc.nc", "16"),
    ("mpc.dt_s", "2.0"),
    ("mpc.u_max_n", "0"),
    ("mpc.du_max_n", "-1"),
    ("mpc.y_max_m", "0"),
    ("mpc.theta_max_rad", "4.0"),
    ("mpc.w_y", "-1"),
    ("mpc.w_theta", "-5"),
    ("mpc.w_du", "0"),
    ("mpc.output_constraints", "\"hard\""),
    ("mpc.qp_solver", "\"quadprog\""),
    ("mpc.slack_weight", "0"),
    ("controller.kind", "\"pid\""),
    ("controller.lqr_q", "[10.0, 1.0, -100.0, 1.0]"),
    ("controller.lqr_r", "0"),
    ("run.duration_s", "0"),
    ("run.deadline_us", "60000"),
    ("run.force_timeout_s", "0.01"),
    ("run.force_timeout_fails", "\"no\""),
    ("run.wait", "\"sleep\""),
    ("run.predictive_margin_us", "50000"),
    ("run.predictive_spin_us", "-1"),
    ("run.pin_cpus", "\"yes\""),
    ("run.plant_cpu", "4096"),
    ("run.controller_cpu", "4096"),
    ("run.fifo_priority", "100"),
    ("run.lock_memory", "1"),
    ("run.timer_slack_ns", "2000000000"),
    ("run.keep_cpu_awake", "\"on\""),
    ("run.fall_angle_rad", "4.0"),
    ("run.stop_on_fall", "1"),
    ("run.connect_timeout_s", "0"),
    ("run.lockstep_timeout_s", "0.01"),
    ("run.hlog_interval_s", "0"),
    ("can.interface", "\"a-very-long-interface-name\""),
    ("can.cart_node_id", "64"),
    ("can.pendulum_node_id", "0"),
    ("can.encoder_rate_hz", "30"),
    ("can.pulley_radius_m", "0"),
    ("can.cart_zero_rev", "inf"),
    ("can.pendulum_zero_rev", "nan"),
    ("can.pendulum_cpr", "16777217"),
    ("can.force_timeout_s", "0"),
    ("can.watchdog_timeout_s", "-1"),
    ("can.heartbeat_period_s", "0"),
    ("can.bridge_cpu", "4096"),
    ("remote.listen", "\"192.168.1.10:7447\""),
    ("remote.token", "\"two words\""),
    ("remote.link_cpu", "4096"),
    ("remote.tls_certificate", "\"bench\\u0000.pem\""),
    ("remote.tls_private_key", "\"key\\u0000.pem\""),
];

#[test]
fn every_key_has_an_out_of_range_test_and_refuses_it_naming_key_value_and_range() {
    let keys = every_key();
    for (key, _) in &keys {
        assert!(OUT_OF_RANGE.iter().any(|(k, _)| k == key), "no out-of-range case for {key}: add one");
    }
    for (key, bad) in OUT_OF_RANGE {
        let error = set(&format!("{key}={bad}")).map(|_| ()).expect_err(&format!("{key}={bad} was accepted"));
        let text = error.to_string();
        eprintln!("{key}={bad}: {text}");
        assert!(text.contains(key), "{key}={bad}: the error does not name the key: {text}");
        match &error {
            ConfigError::OutOfRange { allowed, .. } => assert!(!allowed.is_empty(), "{text}"),
            // Booleans and enumerations are refused by type or by their list of names.
            ConfigError::WrongType { expected, .. } => assert!(!expected.is_empty(), "{text}"),
            other => panic!("{key}={bad}: unexpected error kind {other:?}"),
        }
    }
}

#[test]
fn every_key_refuses_a_value_of_the_wrong_type() {
    for (key, default) in every_key() {
        let wrong = match default {
            toml::Value::String(_) => "3",
            toml::Value::Array(_) => "\"four\"",
            _ => "\"text\"",
        };
        let error = set(&format!("{key}={wrong}")).map(|_| ()).expect_err(&format!("{key}={wrong} was accepted"));
        let text = error.to_string();
        assert!(text.contains(&key) && text.contains(wrong.trim_matches('"')), "{key}={wrong}: {text}");
        assert!(
            matches!(error, ConfigError::WrongType { .. } | ConfigError::OutOfRange { .. }),
            "{key}={wrong}: {text}"
        );
    }
}

fn valid_or_named(result: Result<Config, ConfigError>) -> Result<(), TestCaseError> {
    match result {
        // Whatever is accepted passes validation again (nothing slipped past it).
        Ok(config) => prop_assert!(config.validate().is_ok()),
        Err(e) => prop_assert!(!e.to_string().is_empty()),
    }
    Ok(())
}

proptest! {
    // Fuzzing the configuration parser: random text, random TOML-like lines, random --set
    // arguments. Failing inputs are kept by proptest in tests/proptest-regressions/ (the corpus).
    #![proptest_config(ProptestConfig { cases: 4096, ..ProptestConfig::default() })]

    #[test]
    fn random_configuration_text_never_panics(text in "\\PC{0,200}") {
        valid_or_named(Config::from_toml_str(&text))?;
    }

    #[test]
    fn random_values_for_real_keys_are_accepted_valid_or_refused_by_name(
        index in 0usize..53,
        value in prop_oneof![
            any::<f64>().prop_map(|v| format!("{v:?}")),
            any::<i64>().prop_map(|v| v.to_string()),
            "[a-z]{0,12}".prop_map(|s| format!("\"{s}\"")),
            Just("nan".to_string()), Just("-inf".to_string()), Just("true".to_string()),
            Just("[1.0, 2.0]".to_string()), Just("{ a = 1 }".to_string()), Just("".to_string()),
        ],
    ) {
        let keys = every_key();
        let (key, _) = &keys[index % keys.len()];
        let result = set(&format!("{key}={value}"));
        if let Err(e) = &result {
            let text = e.to_string();
            prop_assert!(text.contains(key.as_str()) || text.contains("--set"), "{key}={value}: {text}");
        }
        valid_or_named(result)?;
    }

    #[test]
    fn random_set_arguments_never_panic(arg in "[a-z_.=\\[\\]\"0-9 -]{0,40}") {
        valid_or_named(set(&arg))?;
    }
}

/// A state message as another build might define it: same name, one field more.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, ZeroCopySend)]
#[type_name("pendulum_hil::StateMsg/v1")]
struct LongerState {
    seq: u64,
    sampled_ns: u64,
    sent_ns: u64,
    state: [f64; 4],
    extra: f64,
}

/// The same layout under another version's name.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, ZeroCopySend)]
#[type_name("pendulum_hil::StateMsg/v0")]
struct OlderState {
    seq: u64,
    sampled_ns: u64,
    sent_ns: u64,
    state: [f64; 4],
}

#[test]
fn a_process_with_another_message_layout_is_refused_with_a_clear_error() {
    let run_id = format!("layout-{}", std::process::id());
    let node = ipc::process_node(&format!("bench-{run_id}")).unwrap();
    let _services = RunServices::new(&node, &run_id, Access::Create).unwrap();
    let name = ipc::service_name(&run_id, "plant", "state");
    let other = ipc::process_node(&format!("other-{run_id}")).unwrap();
    for (error, type_name) in [
        (ipc::channel::<_, LongerState>(&other, &name, Access::Open, 1).err(), "pendulum_hil::StateMsg/v1"),
        (ipc::channel::<_, OlderState>(&other, &name, Access::Open, 1).err(), "pendulum_hil::StateMsg/v0"),
    ] {
        let text = format!("{:#}", error.expect("a service of another layout was opened"));
        eprintln!("{text}");
        assert!(text.contains(&name) && text.contains("another message type") && text.contains(type_name), "{text}");
        assert!(text.contains("rebuild"), "{text}");
    }
    // The right layout opens.
    assert!(RunServices::new(&other, &run_id, Access::Open).is_ok());
}
