//! The floor of a Zenoh hop as the link opens it (`remote_link::session`: a peer on one TCP
//! endpoint, express publishers, the same transport settings): a 56-byte state echoed back as a
//! 48-byte force by a subscriber callback, no shared memory and no controller, beside
//! `tcp_floor` over the same pair of hosts:
//!
//! ```text
//! zenoh_floor serve tcp/10.77.0.1:7449                # on the bench's host
//! zenoh_floor ping tcp/10.77.0.1:7449 3000 1000       # on the target's: count, gap µs
//! ```
//! prints the round trip's p50, p99, p99.9 and max, µs.

use remote_link::session::{self, End};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use zenoh::Wait;

fn main() {
    session::set_runtime_default();
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("serve") => serve(&args[2]),
        Some("ping") => ping(&args[2], args[3].parse().expect("count"), args[4].parse().expect("gap µs")),
        _ => eprintln!("zenoh_floor serve ENDPOINT | zenoh_floor ping ENDPOINT COUNT GAP_US"),
    }
}

fn serve(endpoint: &str) {
    let session = session::open(End::Listen(endpoint), &session::Tls::default()).expect("session");
    let pong = session::loop_publisher(&session, "floor/pong", "floor").expect("publisher");
    let _ping = session
        .declare_subscriber("floor/ping")
        .callback(move |_| {
            let _ = pong.put([0u8; 48]).wait();
        })
        .wait()
        .expect("subscriber");
    loop {
        std::thread::sleep(Duration::from_secs(1));
    }
}

fn ping(endpoint: &str, count: usize, gap_us: u64) {
    let session = session::open(End::Connect(endpoint), &session::Tls::default()).expect("session");
    let ping = session::loop_publisher(&session, "floor/ping", "floor").expect("publisher");
    let (answered, answers) = mpsc::sync_channel::<Instant>(1);
    let _pong = session
        .declare_subscriber("floor/pong")
        .callback(move |_| {
            let _ = answered.try_send(Instant::now());
        })
        .wait()
        .expect("subscriber");
    // The routes are made once both ends declared: ask until the first answer comes.
    while {
        ping.put([0u8; 56]).wait().expect("put");
        answers.recv_timeout(Duration::from_millis(100)).is_err()
    } {}
    let mut round_trips_us = Vec::with_capacity(count);
    for i in 0..count + 100 {
        let sent = Instant::now();
        ping.put([0u8; 56]).wait().expect("put");
        let Ok(at) = answers.recv_timeout(Duration::from_secs(1)) else { continue };
        if i >= 100 {
            round_trips_us.push((at - sent).as_secs_f64() * 1e6);
        }
        std::thread::sleep(Duration::from_micros(gap_us));
    }
    round_trips_us.sort_by(f64::total_cmp);
    let n = round_trips_us.len();
    let at = |q: f64| round_trips_us[((q * n as f64) as usize).min(n - 1)];
    println!(
        "zenoh round trip ({n} of {count} pings answered, {gap_us} µs apart): p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
        at(0.5),
        at(0.99),
        at(0.999),
        round_trips_us[n - 1]
    );
}
