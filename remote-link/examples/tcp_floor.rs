//! The floor of a network hop: a 56-byte state echoed back as a 48-byte force over plain TCP
//! (TCP_NODELAY, one blocking thread each end), as the link's samples go. For the note's
//! comparison with remote-link over the same pair of hosts:
//!
//! ```text
//! tcp_floor serve 10.77.0.1:7448                      # on the bench's host
//! tcp_floor ping 10.77.0.1:7448 3000 1000             # on the target's: count, gap µs
//! ```
//! prints the round trip's p50, p99, p99.9 and max, µs.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("serve") => serve(&args[2]),
        Some("ping") => ping(&args[2], args[3].parse().expect("count"), args[4].parse().expect("gap µs")),
        _ => eprintln!("tcp_floor serve ADDR | tcp_floor ping ADDR COUNT GAP_US"),
    }
}

fn serve(addr: &str) {
    let listener = TcpListener::bind(addr).expect("bind");
    for stream in listener.incoming() {
        let mut stream = stream.expect("accept");
        stream.set_nodelay(true).expect("nodelay");
        let (mut state, force) = ([0u8; 56], [0u8; 48]);
        while stream.read_exact(&mut state).is_ok() {
            if stream.write_all(&force).is_err() {
                break;
            }
        }
    }
}

fn ping(addr: &str, count: usize, gap_us: u64) {
    let mut stream = TcpStream::connect(addr).expect("connect");
    stream.set_nodelay(true).expect("nodelay");
    let (state, mut force) = ([0u8; 56], [0u8; 48]);
    let mut round_trips_us = Vec::with_capacity(count);
    for i in 0..count + 100 {
        let sent = Instant::now();
        stream.write_all(&state).expect("write");
        stream.read_exact(&mut force).expect("read");
        if i >= 100 {
            round_trips_us.push(sent.elapsed().as_secs_f64() * 1e6);
        }
        std::thread::sleep(Duration::from_micros(gap_us));
    }
    round_trips_us.sort_by(f64::total_cmp);
    let at = |q: f64| round_trips_us[((q * count as f64) as usize).min(count - 1)];
    println!(
        "tcp round trip ({count} pings, {gap_us} µs apart): p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
        at(0.5),
        at(0.99),
        at(0.999),
        round_trips_us[count - 1]
    );
}
