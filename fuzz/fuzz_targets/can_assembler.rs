//! The bridge's receive side: any sequence of arrivals is counted once each, in exactly one
//! counter, and every state it assembles is finite.
//!
//! Input: records of 14 bytes: kind (data / remote / error), id (4, LE), flags, length, 7 payload
//! bytes (the 8th is the kind byte of the record, so short inputs still cover 8-byte frames).
#![no_main]

use can_bridge::assembler::Assembler;
use can_bridge::bus::{Arrival, Received};
use can_bridge::mapping::Mapping;
use hil_core::config::Config;
use libfuzzer_sys::fuzz_target;
use std::sync::LazyLock;

static CONFIG: LazyLock<Config> = LazyLock::new(Config::default);

fuzz_target!(|input: &[u8]| {
    let config = &*CONFIG;
    let mapping = Mapping::new(&config.can);
    let mut assembler = Assembler::new(mapping, config.can.cart_node_id as u8, config.can.pendulum_node_id as u8, 1);
    let mut arrivals = 0u64;
    for (i, record) in input.chunks_exact(14).enumerate() {
        let id = u32::from_le_bytes([record[1], record[2], record[3], record[4]]) & 0x1FFF_FFFF;
        let mut data = [0u8; 8];
        data[..7].copy_from_slice(&record[7..14]);
        data[7] = record[0];
        let frame = match record[0] % 8 {
            0 => Received::Remote { id },
            1 => Received::Error { bus_off: record[5] & 1 != 0 },
            _ => Received::Data { id, extended: record[5] & 1 != 0, len: record[6] % 9, data },
        };
        let rx_ns = i as u64 * 1_000;
        arrivals += 1;
        if let Some(assembled) = assembler.on_arrival(&Arrival { frame, rx_ns, read_ns: rx_ns + 1 }) {
            assert!(assembled.state.iter().all(|v| v.is_finite()), "state {:?}", assembled.state);
            assert!(assembled.first_rx_ns <= rx_ns);
        }
    }
    let c = &assembler.counters;
    let counted = c.used + c.unknown_id + c.wrong_length + c.non_finite + c.wrong_format + c.error_frames;
    assert_eq!(counted, arrivals, "{c:?}");
    assert!(c.bus_off <= c.error_frames);
});
