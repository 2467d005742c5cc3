//! Decodes a `candump -L` log with our codec: one JSON line per frame, with the node, the
//! message and its fields, or why the frame is refused. For checking captures by hand and
//! against other decoders (tests/vcan-vm/cantools_check.py).

use can_bridge::codec::{CandumpFrame, Message, decode, parse_candump_line};
use std::io::{BufRead, Write};
use std::process::ExitCode;

fn main() -> ExitCode {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: can-decode FILE.log   (a `candump -L` capture)");
        return ExitCode::from(2);
    };
    let file = match std::fs::File::open(&path) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("can-decode: cannot open {path}: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for (n, line) in std::io::BufReader::new(file).lines().enumerate() {
        let Ok(line) = line else { break };
        let Some(CandumpFrame { time_s: time, id, extended, remote, error, data, len }) = parse_candump_line(&line)
        else {
            continue;
        };
        let head = format!("{{\"line\": {}, \"time\": {time}, \"id\": {id}", n + 1);
        let body = if error {
            "\"refused\": \"error frame\"".to_string()
        } else {
            match decode(id, extended, remote, &data[..len]) {
                Ok((node, message)) => format!("\"node\": {node}, {}", fields(&message)),
                Err(e) => format!("\"refused\": \"{e}\""),
            }
        };
        if writeln!(out, "{head}, {body}}}").is_err() {
            break;
        }
    }
    ExitCode::SUCCESS
}

/// `"message": ..., "fields": {...}` with f32 values printed exactly (as f64).
fn fields(message: &Message) -> String {
    let f = |x: f32| f64::from(x);
    match *message {
        Message::Heartbeat { axis_error, axis_state } => {
            format!(
                "\"message\": \"Heartbeat\", \"fields\": {{\"Axis_Error\": {axis_error}, \"Axis_State\": {axis_state}}}"
            )
        }
        Message::SetAxisState { state } => {
            format!("\"message\": \"Set_Axis_State\", \"fields\": {{\"Axis_Requested_State\": {state}}}")
        }
        Message::EncoderEstimates { pos_rev, vel_rev_s } => format!(
            "\"message\": \"Get_Encoder_Estimates\", \"fields\": {{\"Pos_Estimate\": {:?}, \"Vel_Estimate\": {:?}}}",
            f(pos_rev),
            f(vel_rev_s)
        ),
        Message::SetInputTorque { torque_nm } => {
            format!("\"message\": \"Set_Input_Torque\", \"fields\": {{\"Input_Torque\": {:?}}}", f(torque_nm))
        }
        Message::ClearErrors => "\"message\": \"Clear_Errors\", \"fields\": {}".to_string(),
    }
}
