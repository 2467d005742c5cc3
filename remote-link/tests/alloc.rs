//! The link's per-message work on our side allocates nothing: a sample's type checked and read
//! (a real Zenoh sample, delivered in-process), and the answers and states written, counted by a
//! counting allocator around exactly those calls (Zenoh's own put and delivery allocate inside
//! Zenoh: an Arc'd buffer per message; they are outside the count).

use remote_link::sample::Expect;
use remote_link::wire::{Wire, WireCommand, WireForce, WireState, encode};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use zenoh::Wait;

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: passes every call to the system allocator; counts on the side.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's layout, as given.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: allocated above with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations of this thread during `f`.
fn allocations_in<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCATIONS.load(Ordering::Relaxed) - before)
}

#[test]
fn reading_and_writing_the_link_messages_allocates_nothing() {
    // A session of its own, on no network: its samples are delivered to itself.
    let mut config = zenoh::Config::default();
    for (key, value) in [("listen/endpoints", "[]"), ("scouting/multicast/enabled", "false")] {
        config.insert_json5(key, value).unwrap();
    }
    let session = zenoh::open(config).wait().unwrap();
    let (counted, seen) = mpsc::channel();
    let expect = Expect::<WireState>::new();
    let _subscriber = session
        .declare_subscriber("hil/alloc-test/plant/state")
        .callback(move |sample| {
            // Zenoh's callback thread: the check and the read, counted; then a force written.
            let ((state, force), n) = allocations_in(|| {
                let state = expect.message(&sample);
                let seq = state.as_ref().map_or(0, |s| s.seq);
                let force: [u8; WireForce::SIZE] = encode(&WireForce { seq, ..WireForce::default() });
                (state, force)
            });
            let _ = counted.send((state.map(|s| s.seq), force[0], n));
        })
        .wait()
        .unwrap();
    let publisher =
        remote_link::session::loop_publisher(&session, "hil/alloc-test/plant/state", WireState::TYPE_NAME).unwrap();
    let mut results = Vec::new();
    for seq in 0..200u64 {
        let ((state, _command), n) = allocations_in(|| {
            let state: [u8; WireState::SIZE] = encode(&WireState { seq, state: [0.1; 4], ..WireState::default() });
            let command: [u8; WireCommand::SIZE] = encode(&WireCommand { kind: 1, after_ns: 5, number: seq });
            (state, command)
        });
        assert_eq!(n, 0, "writing a state and a command allocated {n} times");
        publisher.put(state).wait().unwrap();
        results.push(seen.recv_timeout(std::time::Duration::from_secs(5)).expect("delivered"));
    }
    for (i, (seq, first_byte, n)) in results.into_iter().enumerate() {
        assert_eq!(seq, Ok(i as u64), "read back");
        assert_eq!(first_byte, i as u8, "the force answers its seq");
        assert_eq!(n, 0, "sample {i}: checking and reading it allocated {n} times");
    }
    // The count can fail: a refused sample allocates its refusal's text.
    let other =
        remote_link::session::loop_publisher(&session, "hil/alloc-test/plant/state", "pendulum_hil::StateMsg/v0")
            .unwrap();
    other.put([0u8; 56]).wait().unwrap();
    let (seq, _, n) = seen.recv_timeout(std::time::Duration::from_secs(5)).unwrap();
    assert!(seq.is_err() && n > 0, "a refusal is counted: {seq:?}, {n} allocations");
}
