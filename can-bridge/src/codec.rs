//! ODrive "CAN Simple" frames, as a pure codec: no sockets, no allocation.
//!
//! An 11-bit identifier is `node_id << 5 | cmd_id`; payloads are little-endian. The layouts are
//! those of ODrive's own DBC (firmware 0.5 line, `can/odrive-cansimple.dbc` here, the subset
//! we speak). Heartbeat: firmware 0.5 puts the axis error in bytes 0-3 and the axis state in
//! byte 4 (the DBC declares bytes 4-7 as one u32; we send bytes 5-7 as zero, so both readings
//! agree); firmware 0.6 keeps bytes 0-4 and puts other fields in 5-7, which the decoder ignores.

/// Heartbeat, drive -> host: axis error, axis state.
pub const CMD_HEARTBEAT: u8 = 0x01;
/// Set_Axis_State, host -> drive.
pub const CMD_SET_AXIS_STATE: u8 = 0x07;
/// Get_Encoder_Estimates, drive -> host: position (rev) and velocity (rev/s), f32.
pub const CMD_GET_ENCODER_ESTIMATES: u8 = 0x09;
/// Set_Input_Torque, host -> drive: torque (N m), f32.
pub const CMD_SET_INPUT_TORQUE: u8 = 0x0E;
/// Clear_Errors, host -> drive (no payload in firmware 0.5; 0.6 adds one byte).
pub const CMD_CLEAR_ERRORS: u8 = 0x18;

/// ODrive's AXIS_STATE_IDLE.
pub const AXIS_STATE_IDLE: u32 = 1;
/// ODrive's AXIS_STATE_CLOSED_LOOP_CONTROL.
pub const AXIS_STATE_CLOSED_LOOP: u32 = 8;
/// ODrive 0.5's AXIS_ERROR_WATCHDOG_TIMER_EXPIRED.
pub const AXIS_ERROR_WATCHDOG_TIMER_EXPIRED: u32 = 0x800;

/// Largest node id of the 6-bit field.
pub const MAX_NODE_ID: u8 = 63;

/// A message of the protocol subset we speak.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message {
    Heartbeat { axis_error: u32, axis_state: u8 },
    SetAxisState { state: u32 },
    EncoderEstimates { pos_rev: f32, vel_rev_s: f32 },
    SetInputTorque { torque_nm: f32 },
    ClearErrors,
}

/// A classic CAN data frame with an 11-bit identifier.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame {
    /// 11-bit identifier.
    pub id: u16,
    /// Payload length, 0..=8.
    pub len: u8,
    pub data: [u8; 8],
}

impl Frame {
    pub fn payload(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }
}

/// Why a frame was not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("29-bit identifier (CAN Simple uses 11-bit ids)")]
    ExtendedId,
    #[error("remote-request frame")]
    Remote,
    #[error("identifier {0:#05x} above the 11-bit range")]
    IdOutOfRange(u32),
    #[error("command {0:#04x} is not one we speak")]
    UnknownCommand(u8),
    #[error("command {cmd:#04x} with {len} bytes (expected {expected})")]
    WrongLength { cmd: u8, len: usize, expected: &'static str },
    #[error("command {0:#04x} carries a NaN or infinite value")]
    NonFinite(u8),
}

/// The 11-bit identifier of `cmd` for `node`.
pub fn frame_id(node: u8, cmd: u8) -> u16 {
    (u16::from(node & MAX_NODE_ID) << 5) | u16::from(cmd & 0x1F)
}

/// Splits an 11-bit identifier into (node, cmd).
pub fn split_id(id: u16) -> (u8, u8) {
    ((id >> 5) as u8 & MAX_NODE_ID, (id & 0x1F) as u8)
}

/// The frame carrying `message` to or from `node`, with the DBC's length (8 bytes, 0 for
/// Clear_Errors).
pub fn encode(node: u8, message: &Message) -> Frame {
    let mut data = [0u8; 8];
    let (cmd, len) = match *message {
        Message::Heartbeat { axis_error, axis_state } => {
            data[..4].copy_from_slice(&axis_error.to_le_bytes());
            data[4] = axis_state;
            (CMD_HEARTBEAT, 8)
        }
        Message::SetAxisState { state } => {
            data[..4].copy_from_slice(&state.to_le_bytes());
            (CMD_SET_AXIS_STATE, 8)
        }
        Message::EncoderEstimates { pos_rev, vel_rev_s } => {
            data[..4].copy_from_slice(&pos_rev.to_le_bytes());
            data[4..].copy_from_slice(&vel_rev_s.to_le_bytes());
            (CMD_GET_ENCODER_ESTIMATES, 8)
        }
        Message::SetInputTorque { torque_nm } => {
            data[..4].copy_from_slice(&torque_nm.to_le_bytes());
            (CMD_SET_INPUT_TORQUE, 8)
        }
        Message::ClearErrors => (CMD_CLEAR_ERRORS, 0),
    };
    Frame { id: frame_id(node, cmd), len, data }
}

/// Decodes a received frame into (node, message). `id` is the raw identifier, `extended` and
/// `remote` its flags; `payload` may be any length (a CAN FD frame's is up to 64 bytes).
pub fn decode(id: u32, extended: bool, remote: bool, payload: &[u8]) -> Result<(u8, Message), DecodeError> {
    if extended {
        return Err(DecodeError::ExtendedId);
    }
    if remote {
        return Err(DecodeError::Remote);
    }
    if id > 0x7FF {
        return Err(DecodeError::IdOutOfRange(id));
    }
    let (node, cmd) = split_id(id as u16);
    let len = payload.len();
    let u32_at = |i: usize| u32::from_le_bytes([payload[i], payload[i + 1], payload[i + 2], payload[i + 3]]);
    let f32_at = |i: usize| f32::from_bits(u32_at(i));
    let wrong = |expected| Err(DecodeError::WrongLength { cmd, len, expected });
    let message = match cmd {
        CMD_HEARTBEAT => {
            if len != 8 {
                return wrong("8");
            }
            Message::Heartbeat { axis_error: u32_at(0), axis_state: payload[4] }
        }
        CMD_SET_AXIS_STATE => {
            // Tools send 4 bytes (struct.pack('<I')), the DBC says 8: a drive accepts both.
            if len != 4 && len != 8 {
                return wrong("4 or 8");
            }
            Message::SetAxisState { state: u32_at(0) }
        }
        CMD_GET_ENCODER_ESTIMATES => {
            if len != 8 {
                return wrong("8");
            }
            let (pos_rev, vel_rev_s) = (f32_at(0), f32_at(4));
            if !pos_rev.is_finite() || !vel_rev_s.is_finite() {
                return Err(DecodeError::NonFinite(cmd));
            }
            Message::EncoderEstimates { pos_rev, vel_rev_s }
        }
        CMD_SET_INPUT_TORQUE => {
            if len != 4 && len != 8 {
                return wrong("4 or 8");
            }
            let torque_nm = f32_at(0);
            if !torque_nm.is_finite() {
                return Err(DecodeError::NonFinite(cmd));
            }
            Message::SetInputTorque { torque_nm }
        }
        CMD_CLEAR_ERRORS => {
            if len > 1 {
                return wrong("0 or 1");
            }
            Message::ClearErrors
        }
        other => return Err(DecodeError::UnknownCommand(other)),
    };
    Ok((node, message))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identifiers_follow_node_shift_five_or_cmd() {
        // ODrive's documentation: node 3's Set_Input_Torque is 0x06E.
        assert_eq!(frame_id(3, CMD_SET_INPUT_TORQUE), 0x06E);
        assert_eq!(split_id(0x06E), (3, CMD_SET_INPUT_TORQUE));
        assert_eq!(frame_id(63, CMD_CLEAR_ERRORS), 0x7F8);
    }

    #[test]
    fn payload_bytes_are_little_endian_ieee754() {
        // 1.0f32 = 0x3F800000, -2.5f32 = 0xC0200000.
        let f = encode(1, &Message::EncoderEstimates { pos_rev: 1.0, vel_rev_s: -2.5 });
        assert_eq!(f.id, 0x029);
        assert_eq!(f.payload(), &[0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x20, 0xC0]);
        let h = encode(0, &Message::Heartbeat { axis_error: 0x800, axis_state: 8 });
        assert_eq!(h.payload(), &[0x00, 0x08, 0x00, 0x00, 0x08, 0, 0, 0]);
    }

    #[test]
    fn a_firmware_0_6_heartbeat_decodes_its_axis_state() {
        // 0.6: byte 5 procedure result, byte 6 bit 0 trajectory done.
        let payload = [0, 0, 0, 0, 8, 3, 1, 0];
        assert_eq!(decode(0x001, false, false, &payload), Ok((0, Message::Heartbeat { axis_error: 0, axis_state: 8 })));
    }
}

/// The DBC that describes exactly the frames we speak, for a cart drive at `cart` and a
/// pendulum encoder at `pendulum` (the file `can/pendulum-hil.dbc` is this for the default ids).
pub fn dbc(cart: u8, pendulum: u8) -> String {
    use std::fmt::Write;
    let mut s =
        String::from("VERSION \"\"\n\nNS_ :\n\tCM_\n\tSIG_VALTYPE_\n\nBS_:\n\nBU_: Host Cart_Drive Pendulum_Encoder\n");
    let heartbeat = |s: &mut String, prefix: &str, node: u8, sender: &str| {
        let _ = write!(
            s,
            "\nBO_ {} {prefix}_Heartbeat: 8 {sender}\n SG_ Axis_Error : 0|32@1+ (1,0) [0|0] \"\" Host\n SG_ Axis_State : 32|8@1+ (1,0) [0|0] \"\" Host\n",
            frame_id(node, CMD_HEARTBEAT)
        );
    };
    let estimates = |s: &mut String, prefix: &str, node: u8, sender: &str| {
        let _ = write!(
            s,
            "\nBO_ {} {prefix}_Get_Encoder_Estimates: 8 {sender}\n SG_ Pos_Estimate : 0|32@1+ (1,0) [0|0] \"rev\" Host\n SG_ Vel_Estimate : 32|32@1+ (1,0) [0|0] \"rev/s\" Host\n",
            frame_id(node, CMD_GET_ENCODER_ESTIMATES)
        );
    };
    heartbeat(&mut s, "Cart", cart, "Cart_Drive");
    estimates(&mut s, "Cart", cart, "Cart_Drive");
    let _ = write!(
        s,
        "\nBO_ {} Cart_Set_Axis_State: 8 Host\n SG_ Axis_Requested_State : 0|32@1+ (1,0) [0|0] \"\" Cart_Drive\n",
        frame_id(cart, CMD_SET_AXIS_STATE)
    );
    let _ = write!(
        s,
        "\nBO_ {} Cart_Set_Input_Torque: 8 Host\n SG_ Input_Torque : 0|32@1+ (1,0) [0|0] \"Nm\" Cart_Drive\n",
        frame_id(cart, CMD_SET_INPUT_TORQUE)
    );
    let _ = writeln!(s, "\nBO_ {} Cart_Clear_Errors: 0 Host", frame_id(cart, CMD_CLEAR_ERRORS));
    heartbeat(&mut s, "Pendulum", pendulum, "Pendulum_Encoder");
    estimates(&mut s, "Pendulum", pendulum, "Pendulum_Encoder");
    let _ = write!(
        s,
        "\nCM_ \"pendulum-hil: the ODrive CAN Simple frames (firmware 0.5 layouts) of a cart drive at node {cart} and a pendulum encoder at node {pendulum}. Axis_State is byte 4 of the Heartbeat; bytes 5-7 are zero.\";\n\n"
    );
    for (node, signal) in [
        (frame_id(cart, CMD_GET_ENCODER_ESTIMATES), "Pos_Estimate"),
        (frame_id(cart, CMD_GET_ENCODER_ESTIMATES), "Vel_Estimate"),
        (frame_id(cart, CMD_SET_INPUT_TORQUE), "Input_Torque"),
        (frame_id(pendulum, CMD_GET_ENCODER_ESTIMATES), "Pos_Estimate"),
        (frame_id(pendulum, CMD_GET_ENCODER_ESTIMATES), "Vel_Estimate"),
    ] {
        let _ = writeln!(s, "SIG_VALTYPE_ {node} {signal} : 1;");
    }
    s
}

/// One frame of a `candump -L` log.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CandumpFrame {
    /// The capture's timestamp, s.
    pub time_s: f64,
    /// The identifier, without the extended and error flags.
    pub id: u32,
    pub extended: bool,
    pub remote: bool,
    /// An error frame (the error flag of an extended id).
    pub error: bool,
    /// The payload, `len` bytes of it.
    pub data: [u8; 64],
    pub len: usize,
}

/// One line of a `candump -L` log, `(time) iface ID#DATA`; None for lines that are not frames.
pub fn parse_candump_line(line: &str) -> Option<CandumpFrame> {
    let mut parts = line.split_whitespace();
    let time: f64 = parts.next()?.trim_start_matches('(').trim_end_matches(')').parse().ok()?;
    let _interface = parts.next()?;
    let (id_hex, data_hex) = parts.next()?.split_once('#')?;
    let raw = u32::from_str_radix(id_hex, 16).ok()?;
    let extended = id_hex.len() > 3;
    let error = extended && raw & 0x2000_0000 != 0;
    let id = if extended { raw & 0x1FFF_FFFF } else { raw };
    let remote = data_hex.starts_with('R');
    let mut data = [0u8; 64];
    let mut len = 0;
    if !remote {
        // CAN FD lines have a flags nibble after a second '#'.
        let data_hex = data_hex.strip_prefix('#').map_or(data_hex, |d| d.get(1..).unwrap_or(""));
        if data_hex.len() % 2 != 0 || data_hex.len() > 128 {
            return None;
        }
        for (i, pair) in data_hex.as_bytes().chunks(2).enumerate() {
            data[i] = u8::from_str_radix(std::str::from_utf8(pair).ok()?, 16).ok()?;
            len = i + 1;
        }
    }
    Some(CandumpFrame { time_s: time, id, extended, remote, error, data, len })
}
