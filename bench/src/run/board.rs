//! A run whose controller is on the CAN bus itself (a board, or a program standing in for one):
//! before START, the board must engage the cart drive, which hil-bench sees on its own socket.

use super::process::Proc;
use super::supervise::Run;
use anyhow::{Result, bail};
use hil_core::rt::now_ns;
use std::time::{Duration, Instant};

/// Waits until the controller on the bus engages the cart drive: a Set_Axis_State (closed loop)
/// or a Set_Input_Torque to its node, seen on hil-bench's own socket (opened before the board's
/// program was started). False when a signal came first.
pub fn wait_for_board(run: &Run, bus: &can_bridge::bus::Bus, procs: &mut [Proc]) -> Result<bool> {
    use can_bridge::bus::Received;
    use can_bridge::codec::{self, Message};
    let cart = run.config.can.cart_node_id as u8;
    let timeout = Duration::from_secs_f64(run.config.run.connect_timeout_s);
    let since = Instant::now();
    let mut others = 0u64;
    loop {
        if crate::interrupt::requested() {
            return Ok(false);
        }
        super::process::fail_if_one_ended(procs, "before it engaged the cart drive")?;
        if since.elapsed() > timeout {
            bail!(
                "{} did not engage the cart drive within run.connect_timeout_s = {} s: awaited on {} a Set_Axis_State \
                 (closed loop, id {:#05x}) or a Set_Input_Torque (id {:#05x}) to node {cart}, and saw {others} other \
                 frames (the drive's and the encoder's heartbeats among them)",
                run.controller,
                run.config.run.connect_timeout_s,
                run.config.can.interface,
                codec::frame_id(cart, codec::CMD_SET_AXIS_STATE),
                codec::frame_id(cart, codec::CMD_SET_INPUT_TORQUE),
            );
        }
        let Some(arrival) = bus.receive_until(now_ns() + 5_000_000)? else { continue };
        if let Received::Data { id, extended, len, data } = arrival.frame {
            match codec::decode(id, extended, false, &data[..len as usize]) {
                Ok((
                    node,
                    Message::SetAxisState { state: codec::AXIS_STATE_CLOSED_LOOP } | Message::SetInputTorque { .. },
                )) if node == cart => {
                    return Ok(true);
                }
                _ => others += 1,
            }
        } else {
            others += 1;
        }
    }
}
