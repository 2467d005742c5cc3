//! Plant cost per control interval (0.05 s, force held), in the transient and in the settled
//! Coulomb limit cycle, where the cart keeps crossing the stiff friction ramp.

use divan::{Bencher, black_box};
use hil_core::Config;
use plant_proc::Plant;

fn main() {
    divan::main();
}

fn bench_interval(bencher: Bencher, state: [f64; 4], force_n: f64) {
    let config = Config::default();
    let mut plant = Plant::with_state(&config.plant, state);
    let template = plant.clone();
    bencher.bench_local(|| {
        plant.clone_from(&template);
        black_box(plant.step(black_box(force_n), 0.05))
    });
}

/// Mid-swing during the catch from 0.8 rad.
#[divan::bench]
fn transient_interval(bencher: Bencher) {
    bench_interval(bencher, [0.25, 5.6, 0.43, -12.1], 129.0);
}

/// Settled: the cart nearly at rest, force near the Coulomb threshold (a velocity reversal).
#[divan::bench]
fn settled_interval_with_reversal(bencher: Bencher) {
    bench_interval(bencher, [0.004, 0.002, 0.003, -0.01], -1.2);
}
