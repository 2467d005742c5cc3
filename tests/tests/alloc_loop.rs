//! The processes' loops allocate nothing of their own once running: plant-proc's and
//! controller-proc's loops run here in two threads over real iceoryx2 services (1 kHz, real
//! time, the fast MPC path), under a counting global allocator, from 150 ms after START (iceoryx2
//! sets up connections, allocating, on the first receives) to 150 ms before the end.
//!
//! iceoryx2 0.10 itself allocates one reference-counted cell per loaned sample
//! (`ChunkMutSharedState::new`, in process-local memory). Each cycle loans three samples (state,
//! record, force), so the test allows exactly that many allocations per cycle and no more.

use hil_core::ipc::{self, Access, RunServices};
use hil_core::messages::Command;
use hil_tests::config_with;
use std::time::{Duration, Instant};

#[global_allocator]
static GLOBAL: hil_tests::Counting = hil_tests::Counting;

#[test]
fn process_loops_allocate_nothing_after_start() {
    for wait in ["predictive", "spin", "block"] {
        let wait_set = format!("run.wait={wait}");
        let config = config_with(&[
            "mpc.dt_s=0.001",
            "run.deadline_us=500",
            "run.duration_s=0.6",
            "plant.x0=[0.0, 0.0, 0.05, 0.0]",
            "run.pin_cpus=false",
            &wait_set,
        ]);
        let run_id = format!("alloc-{}-{wait}", std::process::id());
        let node = ipc::node(&format!("bench-{run_id}")).unwrap();
        let services = RunServices::new(&node, &run_id, Access::Create).unwrap();
        let commands = services.command.publisher_builder().create().unwrap();
        let records = services.record.subscriber_builder().buffer_size(ipc::TAP_BUFFER).create().unwrap();

        let (c1, id1) = (config.clone(), run_id.clone());
        let plant =
            std::thread::spawn(move || plant_proc::process::run(&c1, &id1, plant_proc::process::Pacing::RealTime));
        let (c2, id2) = (config.clone(), run_id.clone());
        let controller = std::thread::spawn(move || controller_proc::process::run(&c2, &id2, false, &[]));
        let until = Instant::now() + Duration::from_secs(10);
        while !services.loop_connected(2, 0, true, false) {
            assert!(Instant::now() < until, "the loops did not connect");
            std::thread::sleep(Duration::from_millis(1));
        }
        let start_ns = hil_core::rt::now_ns() + 20_000_000;
        commands.send_copy(Command { kind: Command::START, start_ns }).unwrap();
        std::thread::sleep(Duration::from_millis(150));
        let window_start_ns = hil_core::rt::now_ns();
        hil_tests::start_counting();
        std::thread::sleep(Duration::from_millis(300));
        let counted = hil_tests::stop_counting();
        let window_end_ns = hil_core::rt::now_ns();
        // Count the cycles of the window from the plant's records, while it still publishes.
        let (mut cycles, mut fast) = (0, 0);
        loop {
            while let Some(r) = records.receive().unwrap() {
                if r.woke_ns >= window_start_ns && r.woke_ns <= window_end_ns {
                    cycles += 1;
                    fast += usize::from(r.missed == 0 && r.force.path == hil_core::messages::ForceMsg::PATH_FAST);
                }
            }
            if plant.is_finished() {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        commands.send_copy(Command { kind: Command::STOP, start_ns: 0 }).unwrap();
        plant.join().unwrap().unwrap();
        controller.join().unwrap().unwrap();
        eprintln!("{wait}: {counted} allocations in {cycles} cycles ({fast} on the fast path)");
        assert!(cycles > 100, "only {cycles} cycles in the window");
        // Boundary cycles may be half inside the window: allow their loans too.
        assert!(counted <= 3 * (cycles + 2), "{counted} allocations in {cycles} cycles (wait = {wait})");
    }
}
