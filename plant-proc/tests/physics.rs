//! The plant against facts that do not come from its own code: conservation of energy, the
//! stick-slip threshold of Coulomb friction, convergence of the integrator, the normal force.

use hil_core::Config;
use plant_proc::{Plant, coulomb_coefficient, viscous_coefficient};

fn frictionless(model: &str) -> Config {
    Config::load(
        None,
        &[
            format!("plant.model={model}"),
            "plant.mu=0".into(),
            "plant.cart_viscous_ns_per_m=0".into(),
            "plant.hinge_damping_nms_per_rad=0".into(),
        ],
    )
    .unwrap()
}

/// Largest |E(t) - E(0)| over 2 s of unforced motion from [0, 0.5, 0.8, 0].
fn energy_drift_j(model: &str) -> f64 {
    let config = frictionless(model);
    let mut plant = Plant::with_state(&config.plant, [0.0, 0.5, 0.8, 0.0]);
    let e0 = plant.energy_j();
    let mut worst = 0.0f64;
    for _ in 0..40 {
        plant.step(0.0, 0.05);
        worst = worst.max((plant.energy_j() - e0).abs());
    }
    worst
}

#[test]
fn lagrange_model_conserves_energy_and_the_paper_model_does_not() {
    let lagrange = energy_drift_j("lagrange");
    let paper = energy_drift_j("paper");
    eprintln!("energy drift over 2 s: lagrange {lagrange:.3e} J, paper (Eq. 11 as printed) {paper:.3e} J");
    assert!(lagrange < 1e-6, "lagrange drift {lagrange:e} J");
    // The paper's extra term m L y' theta' sin(theta) does work: its drift is physical, not numerical.
    assert!(paper > 1e-3, "paper drift {paper:e} J");
}

#[test]
fn energy_is_exchanged_with_the_force_as_work() {
    // Frictionless, constant force: E(t) - E(0) = u (y(t) - y(0)).
    let config = frictionless("lagrange");
    let mut plant = Plant::with_state(&config.plant, [0.0, 0.0, 0.3, 0.0]);
    let e0 = plant.energy_j();
    for _ in 0..10 {
        plant.step(2.0, 0.05);
    }
    let work = 2.0 * plant.state()[0];
    assert!((plant.energy_j() - e0 - work).abs() < 1e-7, "ΔE {} vs work {work}", plant.energy_j() - e0);
}

#[test]
fn coulomb_friction_holds_the_cart_below_breakaway() {
    // Upright at rest: theta = 0 stays 0 while the cart does not accelerate. The breakaway
    // force is mu (M + m) g = 0.74 N.
    let config = Config::default();
    let p = &config.plant;
    let breakaway = p.mu * (p.cart_mass_kg + p.pole_mass_kg) * p.gravity_mps2;
    let mut held = Plant::with_state(p, [0.0; 4]);
    let mut pushed = Plant::with_state(p, [0.0; 4]);
    for _ in 0..4 {
        held.step(0.9 * breakaway, 0.05);
        pushed.step(1.5 * breakaway, 0.05);
    }
    // Held: the cart creeps inside the friction ramp, slower than v_c.
    assert!(held.state()[1].abs() < p.vc_mps, "held cart moves at {} m/s", held.state()[1]);
    assert!(held.friction(0.9 * breakaway).coulomb_n < 0.0);
    // Pushed: the cart slides; viscous friction (time constant about 0.05 s) brings it to the
    // terminal speed where c_M v balances the net force 0.5 breakaway.
    let terminal = 0.5 * breakaway / p.cart_viscous_ns_per_m;
    let v = pushed.state()[1];
    assert!((v - terminal).abs() < 0.05 * terminal, "pushed cart at {v} m/s, terminal {terminal} m/s");
}

#[test]
fn friction_outputs_follow_eqs_6_and_7() {
    let config = Config::default();
    let p = &config.plant;
    // At rest upright the rail carries the whole weight; no friction at zero speed.
    let at_rest = Plant::with_state(p, [0.0; 4]).friction(0.0);
    assert!((at_rest.normal_n - (p.cart_mass_kg + p.pole_mass_kg) * p.gravity_mps2).abs() < 1e-12);
    assert_eq!(at_rest.coulomb_n, 0.0);
    // Sliding left fast: Coulomb friction mu N pushes right; viscous c_M v as well.
    let sliding = Plant::with_state(p, [0.0, -0.3, 0.0, 0.0]).friction(0.0);
    assert!((sliding.coulomb_n - p.mu * sliding.normal_n).abs() < 1e-12);
    assert!((sliding.viscous_n - 0.3 * p.cart_viscous_ns_per_m).abs() < 1e-12);
    // A swinging pendulum changes the normal force: theta_dot^2 cos(theta) term of Eq. (6).
    let swinging = Plant::with_state(p, [0.0, 0.0, 0.0, 3.0]).friction(0.0);
    let expected = (p.cart_mass_kg + p.pole_mass_kg) * p.gravity_mps2 - p.pole_mass_kg * p.half_length_m * 9.0;
    assert!((swinging.normal_n - expected).abs() < 1e-9, "{} vs {expected}", swinging.normal_n);
}

#[test]
fn friction_functions_match_figs_2_and_3() {
    let (v0, vc) = (1e-6, 1e-4);
    assert_eq!(coulomb_coefficient(0.5e-6, v0, vc), 0.0);
    assert!((coulomb_coefficient(50.5e-6, v0, vc) - 0.5).abs() < 1e-12);
    assert!((coulomb_coefficient(-50.5e-6, v0, vc) + 0.5).abs() < 1e-12);
    assert_eq!(coulomb_coefficient(-1.0, v0, vc), -1.0);
    assert_eq!(viscous_coefficient(0.5e-4, vc), 0.0);
    assert_eq!(viscous_coefficient(-2e-4, vc), 1.0);
}

#[test]
fn integration_converges_through_the_friction_ramp() {
    // A closed-loop-like input that reverses the cart several times (crossing the stiff ramp):
    // the default tolerance agrees with a 1000x tighter one.
    let config = Config::default();
    let mut tight = config.plant.clone();
    tight.integrator_rtol = 1e-12;
    tight.integrator_atol = 1e-13;
    let x0 = [0.0, 0.0, 0.05, 0.0];
    let mut normal = Plant::with_state(&config.plant, x0);
    let mut reference = Plant::with_state(&tight, x0);
    let mut crossings = 0;
    let mut last_sign = 0.0;
    for k in 0..40 {
        let u = 3.0 * (k as f64 * 0.7).sin();
        normal.step(u, 0.05);
        reference.step(u, 0.05);
        let v: f64 = reference.state()[1];
        if v.signum() != last_sign && v != 0.0 {
            crossings += 1;
            last_sign = v.signum();
        }
    }
    assert!(crossings >= 3, "only {crossings} velocity reversals: the test does not cross the ramp");
    for (a, b) in normal.state().iter().zip(reference.state()) {
        assert!((a - b).abs() < 1e-6 * (1.0 + b.abs()), "{:?} vs {:?}", normal.state(), reference.state());
    }
}

#[test]
fn same_inputs_give_the_same_bits() {
    let config = Config::default();
    let run = || {
        let mut plant = Plant::new(&config.plant);
        for k in 0..50 {
            plant.step((k as f64).cos() * 20.0, 0.05);
        }
        plant.state().map(f64::to_bits)
    };
    assert_eq!(run(), run());
}

#[test]
fn the_end_stop_stops_the_cart_and_keeps_the_pendulums_momentum() {
    // Frictionless, no gravity: the cart coasts at 1 m/s with the pendulum upright and at rest
    // (nothing couples them then) into the stop at 0.3 m, at t = 0.3 s. The stop's impulse acts
    // on y alone, so p_θ = ∂T/∂θ̇ = m L cos θ ẏ + 4/3 m L² θ̇ is kept: m L before, hence
    // θ̇ = 3 / (4 L) after; held, with no gravity, the pendulum then turns at that rate.
    let mut config = frictionless("lagrange");
    config.plant.gravity_mps2 = 0.0;
    config.plant.rail_half_length_m = 0.3;
    let mut plant = Plant::with_state(&config.plant, [0.0, 1.0, 0.0, 0.0]);
    let rate = 3.0 / (4.0 * config.plant.half_length_m);
    for k in 1..=10 {
        plant.step(0.0, 0.05);
        let (t, x) = (k as f64 * 0.05, plant.state());
        assert!(x[0] <= 0.3 + 1e-9, "the cart passed the stop: y {} m", x[0]);
        if t > 0.3 + 1e-9 {
            assert_eq!((x[0], x[1]), (0.3, 0.0), "at {t} s the cart is held at the stop");
            assert!((x[3] - rate).abs() < 1e-6 * rate, "θ̇ {} rad/s, expected {rate}", x[3]);
            assert!((x[2] - rate * (t - 0.3)).abs() < 1e-6, "θ {} rad at {t} s", x[2]);
        }
    }
}

#[test]
fn a_force_outward_holds_the_cart_at_the_stop_and_one_inward_frees_it() {
    let mut config = Config::default();
    config.plant.rail_half_length_m = 0.2;
    let mut plant = Plant::with_state(&config.plant, [0.19, 0.5, 0.05, 0.0]);
    for _ in 0..10 {
        plant.step(50.0, 0.01);
    }
    let held = plant.state();
    assert_eq!((held[0], held[1]), (0.2, 0.0), "pushed outward, the cart stays at the stop");
    assert_eq!(plant.at_stop(50.0), 1);
    assert!(held[2] != 0.05, "the pendulum swings on the stopped cart");
    plant.step(-50.0, 0.05);
    assert!(plant.state()[0] < 0.2 && plant.state()[1] < 0.0, "pulled inward, it leaves: {:?}", plant.state());
    assert_eq!(plant.at_stop(-50.0), 0);
}
