//! The closed loop on the nonlinear plant: Coulomb friction leaves a limit cycle, without it the
//! loop comes to rest, and the force limit holds.

use bench::csv::Row;
use bench::metrics::peak_to_peak;
use bench::sim::simulate;
use hil_core::Config;
use hil_core::ControllerKind;
use hil_tests::config_with;

/// 10 s of closed loop from 0.2 rad, with overrides after that start.
fn run(sets: &[&str]) -> Vec<Row> {
    let mut all = vec!["plant.x0=[0.0, 0.0, 0.2, 0.0]"];
    all.extend_from_slice(sets);
    simulate(&config_with(&all), ControllerKind::Mpc).unwrap().rows
}

#[test]
fn coulomb_friction_leaves_a_fluctuation_and_its_absence_does_not() {
    let with = run(&[]);
    let without = run(&["plant.mu=0"]);
    let (pp_with, pp_without) = (peak_to_peak(&with, 8.0, |r| r.state[2]), peak_to_peak(&without, 8.0, |r| r.state[2]));
    eprintln!("theta peak-to-peak over 8-10 s: mu 0.05 {pp_with:.3e} rad, mu 0 {pp_without:.3e} rad");
    assert!(pp_with > 5e-3 && pp_with < 0.2, "mu = 0.05: {pp_with} rad");
    assert!(pp_without < 1e-4, "mu = 0: {pp_without} rad");
    // Both are upright and near the origin.
    for rows in [&with, &without] {
        let last = rows.last().unwrap();
        assert!(last.state[2].abs() < 0.05 && last.state[0].abs() < 0.1, "{last:?}");
    }
}

#[test]
fn the_force_limit_holds_while_it_binds() {
    // From 0.6 rad the 50 N limit binds and the loop still catches the pendulum; from 0.8 rad it
    // binds for the whole run (the pendulum falls), and the limit holds all the same.
    for (start, caught) in [(0.6, true), (0.8, false)] {
        let x0 = format!("plant.x0=[0.0, 0.0, {start}, 0.0]");
        let rows = run(&["mpc.u_max_n=50", &x0]);
        let worst = rows.iter().map(|r| r.force_n.abs()).fold(0.0, f64::max);
        assert!(worst <= 50.0, "|u| reached {worst} N from {start} rad");
        assert!(worst > 49.9, "the limit never bound ({worst} N) from {start} rad: the test tests nothing");
        let last = rows.last().unwrap();
        assert_eq!(last.state[2].abs() < 0.05, caught, "from {start} rad: {last:?}");
    }
}

#[test]
fn the_default_case_is_caught() {
    // The embedded default (the paper's X0 = [0, 0, 0.8, 0]) must be a loop that works.
    let config = Config::default();
    let rows = simulate(&config, ControllerKind::Mpc).unwrap().rows;
    let last = rows.last().unwrap();
    assert!(last.state[2].abs() < 0.05 && last.state[0].abs() < 0.1, "{last:?}");
}

#[test]
fn without_a_controller_the_pendulum_falls() {
    let config = Config::default();
    let rows = simulate(&config, ControllerKind::None).unwrap().rows;
    assert!(rows.iter().all(|r| r.force_n == 0.0));
    assert!(rows.iter().any(|r| r.state[2].abs() > std::f64::consts::FRAC_PI_2));
}
