//! docs/protocol.md is the contract foreign controllers are written from: its message tables
//! (every field's name, type, offset and size, each message's iceoryx2 type name, size and
//! alignment) must be exactly the Rust structs'. (python/tests/test_protocol.py holds the
//! Python structures to the same tables.)

use hil_core::messages::{BridgeRecord, BusCounters, Command, ForceMsg, LinkRecord, PlantRecord, StateMsg};
use iceoryx2::prelude::ZeroCopySend;
use std::mem::{align_of, offset_of, size_of, size_of_val};

/// One field as the document gives it: name, type, offset, size.
#[derive(Debug, PartialEq, Clone)]
struct Field {
    name: String,
    ty: String,
    offset: usize,
    size: usize,
}

/// One message as the document gives it.
#[derive(Debug, PartialEq)]
struct Message {
    name: String,
    type_name: String,
    size: usize,
    align: usize,
    fields: Vec<Field>,
}

/// The last segment of a Rust type's name, as the document writes it: `u64`, `[f64; 4]`, `ForceMsg`.
fn short(type_name: &str) -> String {
    match type_name.rsplit_once("::") {
        Some((_, last)) if !type_name.starts_with('[') => last.to_string(),
        _ => type_name.to_string(),
    }
}

fn type_name_of<F>(_: &F) -> String {
    short(std::any::type_name::<F>())
}

macro_rules! message {
    ($t:ty, [$($field:ident),* $(,)?]) => {{
        let value = <$t>::default();
        Message {
            name: stringify!($t).to_string(),
            // SAFETY: reads the name the message type declares; nothing else.
            type_name: unsafe { <$t as ZeroCopySend>::type_name() }.to_string(),
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$(Field {
                name: stringify!($field).to_string(),
                ty: type_name_of(&value.$field),
                offset: offset_of!($t, $field),
                size: size_of_val(&value.$field),
            }),*],
        }
    }};
}

fn rust_messages() -> Vec<Message> {
    vec![
        message!(StateMsg, [seq, sampled_ns, sent_ns, state]),
        message!(ForceMsg, [seq, sampled_ns, state_sent_ns, received_ns, sent_ns, force_n, solve_ns, path, iterations]),
        message!(Command, [kind, start_ns]),
        message!(
            PlantRecord,
            [
                seq,
                scheduled_ns,
                woke_ns,
                state,
                force_n,
                force,
                applied_ns,
                missed,
                safe,
                force_flags,
                kind,
                friction_n,
                torque_frame_index,
                torque_frame_rx_ns,
                axis_state,
                axis_error,
                estimates_sent_ns
            ]
        ),
        message!(
            BusCounters,
            [
                used,
                unknown_id,
                wrong_length,
                non_finite,
                wrong_format,
                error_frames,
                bus_off,
                injected_dropped_rx,
                injected_dropped_tx,
                injected_corrupted
            ]
        ),
        message!(
            BridgeRecord,
            [
                kind,
                seq,
                torque_frame_index,
                from_ns,
                to_ns,
                torque_nm,
                state,
                force_flags,
                axis_state,
                axis_error,
                counters
            ]
        ),
        message!(
            LinkRecord,
            [
                kind,
                seq,
                state_put_ns,
                force_taken_ns,
                target_turn_ns,
                step_ns,
                states_put,
                forces_taken,
                forces_unmatched,
                refused,
                dropped_by_fault,
                delayed_by_fault,
                wrong_tokens,
                joins_already_joined,
                joins_another_joining
            ]
        ),
    ]
}

/// The messages of docs/protocol.md: each `### \`Name\`` heading's line gives the type name,
/// size and alignment; the table under it the fields (padding rows skipped).
fn documented_messages(doc: &str) -> Vec<Message> {
    let mut messages: Vec<Message> = Vec::new();
    // A section heading ends the message tables (the Zenoh keys' table is not a message's).
    let mut in_message = false;
    for line in doc.lines() {
        if line.starts_with("## ") {
            in_message = false;
        }
        if let Some(rest) = line.strip_prefix("### `") {
            in_message = true;
            // ### `StateMsg`: `pendulum_hil::StateMsg/v1`, 56 bytes, alignment 8
            let (name, rest) = rest.split_once('`').expect("a name in backticks");
            let ticked: Vec<&str> = rest.split('`').collect();
            let numbers: Vec<usize> = rest
                .rsplit_once('`')
                .map(|(_, tail)| tail)
                .unwrap_or_default()
                .split(|c: char| !c.is_ascii_digit())
                .filter(|s| !s.is_empty())
                .map(|s| s.parse().expect("a number"))
                .collect();
            assert_eq!(numbers.len(), 2, "heading {line:?}: expected `N bytes, alignment A`");
            messages.push(Message {
                name: name.to_string(),
                type_name: ticked.get(1).expect("a type name in backticks").to_string(),
                size: numbers[0],
                align: numbers[1],
                fields: Vec::new(),
            });
        } else if let Some(message) = messages.last_mut().filter(|_| in_message)
            && line.starts_with("| `")
        {
            let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            assert!(cells.len() >= 4, "row {line:?}: expected field | type | offset | size | ...");
            message.fields.push(Field {
                name: cells[0].trim_matches('`').to_string(),
                ty: cells[1].trim_matches('`').to_string(),
                offset: cells[2].parse().unwrap_or_else(|_| panic!("row {line:?}: offset")),
                size: cells[3].parse().unwrap_or_else(|_| panic!("row {line:?}: size")),
            });
        }
    }
    messages
}

#[test]
fn the_protocol_document_gives_every_message_exactly_as_the_rust_structs_lay_it_out() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/protocol.md");
    let doc = std::fs::read_to_string(path).expect("docs/protocol.md");
    let documented = documented_messages(&doc);
    let rust = rust_messages();
    let names = |m: &[Message]| m.iter().map(|m| m.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&documented), names(&rust), "the document's messages, in order");
    for (doc_msg, rust_msg) in documented.iter().zip(&rust) {
        assert_eq!(doc_msg, rust_msg, "docs/protocol.md's {} differs from the Rust struct", rust_msg.name);
    }
    // The fields tile the struct: each starts at or after the last one's end, none runs past it.
    for m in &rust {
        let mut end = 0;
        for f in &m.fields {
            assert!(f.offset >= end && f.offset + f.size <= m.size, "{}.{} overlaps or overruns", m.name, f.name);
            end = f.offset + f.size;
        }
    }
}

#[test]
fn a_mismatched_table_is_caught() {
    // The comparison above can fail: one offset moved in a copy of the document.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/protocol.md");
    let doc = std::fs::read_to_string(path).expect("docs/protocol.md");
    let moved = doc.replacen("| `force_n` | f64 | 40 | 8 |", "| `force_n` | f64 | 48 | 8 |", 1);
    assert_ne!(moved, doc, "the ForceMsg row of force_n is as this test expects");
    let documented = documented_messages(&moved);
    let force = documented.iter().find(|m| m.name == "ForceMsg").expect("ForceMsg");
    let rust = rust_messages();
    assert_ne!(Some(force), rust.iter().find(|m| m.name == "ForceMsg"));
}
