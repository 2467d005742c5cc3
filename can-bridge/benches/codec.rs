//! Per-frame cost of the bridge's pure work: encode, decode, and assembling a state from a pair.

use can_bridge::assembler::Assembler;
use can_bridge::bus::{Arrival, Received};
use can_bridge::codec::{Message, decode, encode};
use can_bridge::mapping::Mapping;
use divan::black_box;

fn main() {
    divan::main();
}

#[divan::bench]
fn encode_torque() -> can_bridge::codec::Frame {
    encode(black_box(0), &Message::SetInputTorque { torque_nm: black_box(0.37) })
}

#[divan::bench]
fn decode_estimates(bencher: divan::Bencher) {
    let frame = encode(1, &Message::EncoderEstimates { pos_rev: 0.031, vel_rev_s: -0.2 });
    bencher.bench(|| decode(black_box(u32::from(frame.id)), false, false, black_box(frame.payload())));
}

#[divan::bench]
fn assemble_state_from_a_pair(bencher: divan::Bencher) {
    let mapping = Mapping::new(&hil_core::Config::default().can);
    let mut assembler = Assembler::new(mapping, 0, 1, 1);
    let arrival = |node: u8| {
        let f = encode(node, &Message::EncoderEstimates { pos_rev: 0.5, vel_rev_s: 0.1 });
        Arrival {
            frame: Received::Data { id: u32::from(f.id), extended: false, len: f.len, data: f.data },
            rx_ns: 1,
            read_ns: 2,
        }
    };
    let (cart, pendulum) = (arrival(0), arrival(1));
    bencher.bench_local(|| {
        assembler.on_arrival(black_box(&cart));
        assembler.on_arrival(black_box(&pendulum))
    });
}
