//! The processes' loops allocate nothing of their own once running: plant-proc's and
//! controller-proc's loops run here in two threads over real iceoryx2 services (1 kHz, real
//! time), each thread's allocations counted on its own (the test harness's
//! and this test's threads allocate as they like), per operation the loop performed.
//!
//! iceoryx2 0.10 itself allocates one reference-counted cell per loaned sample
//! (`ChunkMutSharedState::new`, in process-local memory). The plant loans two samples a cycle
//! (state, record), the controller one per answer (force); so the test allows exactly that many
//! allocations per operation, counted from the messages themselves, and no more. A loop that is
//! starved of CPU performs fewer operations and is allowed fewer allocations: the verdict does
//! not depend on how fast the machine is or how busy.
//!
//! The MPC is kept on its fast path whatever the timing: force and rate limits far beyond any
//! force this loop asks for. A starved loop loses the pendulum, and then the paper's limits
//! would bind and send steps to Clarabel, whose first solve of each new working set builds a
//! solver (allocating); that path is `alloc_steps.rs`'s to test, after its warm-up.

use hil_core::ipc::{self, Access, RunServices};
use hil_core::messages::{Command, ForceMsg, PlantRecord};
use hil_tests::{WatchedThread, config_with, watch};
use std::sync::mpsc;
use std::time::{Duration, Instant};

#[global_allocator]
static GLOBAL: hil_tests::Counting = hil_tests::Counting;

/// Plant cycles to watch (about 0.25 s at 1 kHz on an idle machine, longer on a busy one).
const WATCHED_CYCLES: usize = 250;

#[test]
fn process_loops_allocate_nothing_after_start() {
    for wait in ["predictive", "spin", "block"] {
        let wait_set = format!("run.wait={wait}");
        let config = config_with(&[
            "mpc.dt_s=0.001",
            "run.deadline_us=500",
            "run.duration_s=3",
            "plant.x0=[0.0, 0.0, 0.05, 0.0]",
            "mpc.u_max_n=1e5",
            "mpc.du_max_n=1e5",
            "run.pin_cpus=false",
            // A busy machine can starve the controller for the force timeout; the run then ends
            // there by default (the plant waits for STOP): here it goes on, the loops watched.
            "run.force_timeout_fails=false",
            &wait_set,
        ]);
        let run_id = format!("alloc-{}-{wait}", std::process::id());
        let node = ipc::node(&format!("bench-{run_id}")).unwrap();
        let services = RunServices::new(&node, &run_id, Access::Create).unwrap();
        let commands = services.command.publisher_builder().create().unwrap();
        let records = services.record.subscriber_builder().buffer_size(ipc::TAP_BUFFER).create().unwrap();
        let forces = services.force.subscriber_builder().buffer_size(ipc::TAP_BUFFER).create().unwrap();

        let (watched_tx, watched_rx) = mpsc::channel();
        let (c1, id1, tx1) = (config.clone(), run_id.clone(), watched_tx.clone());
        let plant = std::thread::spawn(move || {
            tx1.send(("plant", WatchedThread::this())).unwrap();
            plant_proc::process::run(&c1, &id1, plant_proc::process::Pacing::RealTime)
        });
        let (c2, id2, tx2) = (config.clone(), run_id.clone(), watched_tx);
        let controller = std::thread::spawn(move || {
            tx2.send(("controller", WatchedThread::this())).unwrap();
            controller_proc::process::run(&c2, &id2, false, &[])
        });
        let mut threads: Vec<(&str, WatchedThread)> = (0..2).map(|_| watched_rx.recv().unwrap()).collect();
        threads.sort_by_key(|(name, _)| *name);
        let [(_, controller_thread), (_, plant_thread)] = [threads[0], threads[1]];
        // Connecting (iceoryx2 allocates then) may take long on a busy machine.
        let until = Instant::now() + Duration::from_secs(60);
        while !services.missing_ports(2, 1, true, false).is_empty() {
            assert!(Instant::now() < until, "the loops did not connect within 60 s");
            std::thread::sleep(Duration::from_millis(1));
        }
        let start_ns = hil_core::rt::now_ns() + 20_000_000;
        commands.send_copy(Command { kind: Command::START, start_ns }).unwrap();
        // The first receives set up the connections (allocating): watch from 150 ms on.
        std::thread::sleep(Duration::from_millis(150));
        let mut cycles: Vec<PlantRecord> = Vec::new();
        let mut answers: Vec<ForceMsg> = Vec::new();
        let take = |cycles: &mut Vec<PlantRecord>, answers: &mut Vec<ForceMsg>| {
            while let Some(r) = records.receive().unwrap() {
                cycles.push(*r);
            }
            while let Some(f) = forces.receive().unwrap() {
                answers.push(*f);
            }
        };
        take(&mut cycles, &mut answers);
        let window_start_ns = hil_core::rt::now_ns();
        watch(true);
        // Watch a number of cycles, however long the plant takes for them.
        // (A plant whose loop ended, its last record sent, runs no more cycles: not waited for.)
        while cycles.iter().filter(|r| r.woke_ns >= window_start_ns && !r.is_exit()).count() < WATCHED_CYCLES
            && !plant.is_finished()
            && !cycles.iter().any(PlantRecord::is_exit)
        {
            std::thread::sleep(Duration::from_millis(5));
            take(&mut cycles, &mut answers);
        }
        watch(false);
        let window_end_ns = hil_core::rt::now_ns();
        let (plant_allocations, controller_allocations) = (plant_thread.allocations(), controller_thread.allocations());
        // As hil-bench does: STOP, then the processes end (a plant that ran every sample waits
        // for it, so that its records outlive it until they are taken).
        commands.send_copy(Command { kind: Command::STOP, start_ns: 0 }).unwrap();
        let plant_result = plant.join().unwrap();
        let controller_result = controller.join().unwrap();
        take(&mut cycles, &mut answers);
        plant_thread.release();
        controller_thread.release();
        plant_result.unwrap();
        controller_result.unwrap();

        let inside = |ns: u64| ns >= window_start_ns && ns <= window_end_ns;
        let plant_cycles = cycles.iter().filter(|r| inside(r.woke_ns)).count();
        let sent = answers.iter().filter(|f| inside(f.sent_ns)).count();
        let fast = cycles.iter().filter(|r| inside(r.woke_ns) && r.missed == 0).count();
        let off_fast_path = answers.iter().filter(|f| inside(f.sent_ns) && f.path != ForceMsg::PATH_FAST).count();
        eprintln!(
            "{wait}: plant {plant_allocations} allocations in {plant_cycles} cycles; controller \
             {controller_allocations} in {sent} answers ({fast} in time, {off_fast_path} not on the fast path); window {:.1} ms",
            (window_end_ns - window_start_ns) as f64 * 1e-6
        );
        assert!(plant_cycles >= WATCHED_CYCLES, "the plant ran {plant_cycles} cycles in the window");
        assert!(sent > 0, "the controller never answered in the window");
        assert_eq!(off_fast_path, 0, "answers off the fast path: the limits are not far enough for this test");
        // A loan is made ahead of its send: an operation at each end of the window may be half
        // inside it.
        assert!(
            plant_allocations <= 2 * (plant_cycles + 1),
            "plant: {plant_allocations} allocations in {plant_cycles} cycles of two loans each (wait = {wait})"
        );
        assert!(
            controller_allocations <= sent + 1,
            "controller: {controller_allocations} allocations in {sent} answers of one loan each (wait = {wait})"
        );
    }
}
