//! The whole 10 s closed loop of `hil-bench sim` (200 MPC steps, plant integration included).

use bench::sim::simulate;
use divan::{Bencher, black_box};
use hil_core::Config;
use hil_core::ControllerKind;

fn main() {
    divan::main();
}

/// The embedded default: the paper's Tables 1 and 2 from X0 = [0, 0, 0.8, 0].
#[divan::bench]
fn default_10s(bencher: Bencher) {
    let config = Config::default();
    bencher.bench_local(|| black_box(simulate(&config, ControllerKind::Mpc).unwrap().rows.len()));
}

/// No Coulomb friction: the cart idles near zero speed, where viscous friction switches on and
/// off at v_c (a discontinuity the integrator must step through).
#[divan::bench]
fn frictionless_10s(bencher: Bencher) {
    let config = Config::load(None, &["plant.mu=0".into()]).unwrap();
    bencher.bench_local(|| black_box(simulate(&config, ControllerKind::Mpc).unwrap().rows.len()));
}
