//! The codec against the protocol's rules, over random frames: every message round-trips, and
//! truncated, oversized and random frames are refused cleanly or decode to something that
//! re-encodes to the same meaning.

use can_bridge::codec::*;
use proptest::prelude::*;

fn message() -> impl Strategy<Value = Message> {
    let finite = -1e30f32..1e30f32;
    prop_oneof![
        (any::<u32>(), any::<u8>()).prop_map(|(axis_error, axis_state)| Message::Heartbeat { axis_error, axis_state }),
        any::<u32>().prop_map(|state| Message::SetAxisState { state }),
        (finite.clone(), finite.clone())
            .prop_map(|(pos_rev, vel_rev_s)| Message::EncoderEstimates { pos_rev, vel_rev_s }),
        finite.prop_map(|torque_nm| Message::SetInputTorque { torque_nm }),
        Just(Message::ClearErrors),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4096))]

    #[test]
    fn every_message_round_trips(node in 0u8..=63, message in message()) {
        let frame = encode(node, &message);
        prop_assert!(frame.id <= 0x7FF);
        prop_assert_eq!(decode(u32::from(frame.id), false, false, frame.payload()), Ok((node, message)));
    }

    #[test]
    fn truncated_and_oversized_frames_are_refused(node in 0u8..=63, message in message(), cut in 0usize..8, extra in 1usize..57) {
        let frame = encode(node, &message);
        let id = u32::from(frame.id);
        let accepted_short = match message {
            Message::SetAxisState { .. } | Message::SetInputTorque { .. } => cut == 4,
            Message::ClearErrors => true,
            _ => false,
        };
        if cut < frame.payload().len() && !accepted_short {
            let refused = matches!(decode(id, false, false, &frame.payload()[..cut]), Err(DecodeError::WrongLength { .. }));
            prop_assert!(refused, "{:?} cut to {} bytes", message, cut);
        }
        let mut long = frame.payload().to_vec();
        long.resize(8 + extra, 0xAA);
        let refused = matches!(decode(id, false, false, &long), Err(DecodeError::WrongLength { .. }));
        prop_assert!(refused, "{:?} with {} bytes", message, long.len());
    }

    #[test]
    fn random_frames_decode_cleanly_or_not_at_all(
        id in 0u32..0x2000_0000,
        extended in any::<bool>(),
        remote in any::<bool>(),
        payload in proptest::collection::vec(any::<u8>(), 0..=64),
    ) {
        // A refused frame is fine; an accepted one must be what it claims.
        if let Ok((node, message)) = decode(id, extended, remote, &payload) {
            prop_assert!(!extended && !remote && id <= 0x7FF);
            prop_assert_eq!(split_id(id as u16).0, node);
            // What was accepted means the same once re-encoded (the DBC's length).
            let again = encode(node, &message);
            prop_assert_eq!(u32::from(again.id), id);
            prop_assert_eq!(decode(id, false, false, again.payload()), Ok((node, message)));
            if let Message::EncoderEstimates { pos_rev, vel_rev_s } = message {
                prop_assert!(pos_rev.is_finite() && vel_rev_s.is_finite());
            }
            if let Message::SetInputTorque { torque_nm } = message {
                prop_assert!(torque_nm.is_finite());
            }
        }
    }
}

#[test]
fn non_finite_values_are_refused() {
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut frame = encode(1, &Message::EncoderEstimates { pos_rev: 0.0, vel_rev_s: 0.0 });
        frame.data[4..8].copy_from_slice(&bad.to_le_bytes());
        assert_eq!(
            decode(u32::from(frame.id), false, false, frame.payload()),
            Err(DecodeError::NonFinite(CMD_GET_ENCODER_ESTIMATES))
        );
        let mut torque = encode(0, &Message::SetInputTorque { torque_nm: 0.0 });
        torque.data[..4].copy_from_slice(&bad.to_le_bytes());
        assert_eq!(
            decode(u32::from(torque.id), false, false, torque.payload()),
            Err(DecodeError::NonFinite(CMD_SET_INPUT_TORQUE))
        );
    }
}

#[test]
fn the_repository_dbc_is_the_one_for_the_default_node_ids() {
    let config = hil_core::Config::default();
    let file = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/can/pendulum-hil.dbc")).unwrap();
    assert_eq!(
        file,
        dbc(config.can.cart_node_id as u8, config.can.pendulum_node_id as u8),
        "regenerate it: cargo run -p can-bridge --bin can-dbc > can-bridge/can/pendulum-hil.dbc"
    );
}

#[test]
fn candump_lines_parse_as_candump_writes_them() {
    let f = parse_candump_line("(1702580000.123456) vcan0 029#0000803F000020C0").unwrap();
    assert_eq!(
        (f.time_s, f.id, f.extended, f.remote, f.error, f.len),
        (1702580000.123456, 0x029, false, false, false, 8)
    );
    assert_eq!(&f.data[..8], &[0, 0, 0x80, 0x3F, 0, 0, 0x20, 0xC0]);
    let f = parse_candump_line("(1.0) vcan0 1ABCDEF0#R").unwrap();
    assert_eq!((f.id, f.extended, f.remote, f.len), (0x1ABCDEF0, true, true, 0));
    assert!(parse_candump_line("(1.0) vcan0 20000004#0004000000000000").unwrap().error);
    assert!(parse_candump_line("not a frame").is_none());
}
