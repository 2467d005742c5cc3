//! CAN Simple decoder: any frame a bus can deliver (11- or 29-bit id, remote or not, 0 to 64
//! payload bytes) decodes or is refused without panicking, and whatever decodes is a message we
//! can send again: encoding it gives a frame that decodes to the same node and message.
//!
//! Input: 4 bytes of raw id (LE), 1 byte of flags (bit 0 extended, bit 1 remote), the payload.
#![no_main]

use can_bridge::codec::{Message, decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let Some((head, payload)) = input.split_at_checked(5) else { return };
    let id = u32::from_le_bytes([head[0], head[1], head[2], head[3]]);
    let (extended, remote) = (head[4] & 1 != 0, head[4] & 2 != 0);
    let payload = &payload[..payload.len().min(64)];
    let Ok((node, message)) = decode(id, extended, remote, payload) else { return };
    assert!(!extended && !remote && id <= 0x7FF, "accepted id {id:#x} ext {extended} rtr {remote}");
    if let Message::EncoderEstimates { pos_rev, vel_rev_s } = message {
        assert!(pos_rev.is_finite() && vel_rev_s.is_finite(), "non-finite estimate accepted: {message:?}");
    }
    if let Message::SetInputTorque { torque_nm } = message {
        assert!(torque_nm.is_finite(), "non-finite torque accepted: {message:?}");
    }
    let frame = encode(node, &message);
    assert_eq!(frame.id as u32, id, "re-encoded id");
    let again = decode(u32::from(frame.id), false, false, frame.payload());
    assert_eq!(again, Ok((node, message)), "re-encoded {message:?} as {frame:?}");
});
