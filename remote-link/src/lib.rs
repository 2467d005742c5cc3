//! Carries a run's iceoryx2 services over Zenoh, so that its controller runs on another computer:
//! the bench's end in controller-proc's place, the target's end under `hil-bench join`.

pub mod bench_side;
pub mod sample;
pub mod session;
pub mod target_side;
pub mod wire;
