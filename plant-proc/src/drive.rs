//! The emulated ODrive axis as a plain struct: axis states, errors, the input torque (clamped to
//! the axis's torque limit, as a drive's current limit does), and the watchdog that zeroes the
//! torque when commands stop coming.

use can_bridge::codec::{AXIS_ERROR_WATCHDOG_TIMER_EXPIRED, AXIS_STATE_CLOSED_LOOP, AXIS_STATE_IDLE, Message};

/// One emulated axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drive {
    pub axis_state: u32,
    pub axis_error: u32,
    /// Last commanded torque, N m (applied only in closed-loop control).
    input_torque_nm: f64,
    /// When the watchdog was last fed (entering closed loop, or a torque command), ns.
    fed_ns: u64,
    /// Watchdog timeout, ns (0: off).
    watchdog_ns: u64,
    /// The largest |torque| the axis produces, N m: a command beyond it is clamped.
    torque_limit_nm: f64,
    /// Set_Input_Torque frames received, and those clamped to the torque limit.
    pub torque_frames: u64,
    pub torque_clamped: u64,
    /// [`hil_core::safety`] flags of the last torque command (CLAMPED, or 0).
    pub last_torque_flags: u32,
    /// The rig's emergency stop was pressed: idle for good, whatever the bus says.
    pub stopped: bool,
}

impl Drive {
    /// An idle axis without errors; `watchdog_ns` = 0 turns the watchdog off.
    pub fn new(watchdog_ns: u64, torque_limit_nm: f64) -> Drive {
        Drive {
            axis_state: AXIS_STATE_IDLE,
            axis_error: 0,
            input_torque_nm: 0.0,
            fed_ns: 0,
            watchdog_ns,
            torque_limit_nm,
            torque_frames: 0,
            torque_clamped: 0,
            last_torque_flags: 0,
            stopped: false,
        }
    }

    /// The emergency stop: idle now, and closed-loop control refused from then on.
    pub fn emergency_stop(&mut self) {
        self.stopped = true;
        self.go_idle();
    }

    /// The torque the motor produces now, N m.
    pub fn torque_nm(&self) -> f64 {
        if self.axis_state == AXIS_STATE_CLOSED_LOOP { self.input_torque_nm } else { 0.0 }
    }

    /// Acts on a command addressed to this axis at `now_ns`. Returns true for a torque command.
    pub fn on_message(&mut self, message: &Message, now_ns: u64) -> bool {
        match *message {
            Message::SetInputTorque { torque_nm } => {
                self.torque_frames += 1;
                // (The codec refuses a non-finite torque: it never gets here.) Compared as the frame
                // carries it: a bridge's torque at the limit, rounded to f32, is not beyond it.
                let limit_nm = self.torque_limit_nm as f32;
                let (torque_nm, flags) = match torque_nm.abs() > limit_nm {
                    true => (f64::from(torque_nm.clamp(-limit_nm, limit_nm)), hil_core::safety::CLAMPED),
                    false => (f64::from(torque_nm), 0),
                };
                self.torque_clamped += u64::from(flags & hil_core::safety::CLAMPED != 0);
                self.last_torque_flags = flags;
                self.input_torque_nm = torque_nm;
                self.fed_ns = now_ns;
                return true;
            }
            // A drive with an error refuses to leave idle until the error is cleared.
            Message::SetAxisState { state: AXIS_STATE_CLOSED_LOOP } if self.axis_error == 0 && !self.stopped => {
                self.axis_state = AXIS_STATE_CLOSED_LOOP;
                self.fed_ns = now_ns;
            }
            Message::SetAxisState { state: AXIS_STATE_IDLE } => self.go_idle(),
            Message::ClearErrors => self.axis_error = 0,
            // Other states (calibration, ...) and messages: nothing to emulate.
            _ => {}
        }
        false
    }

    /// Expires the watchdog if it was not fed in time; true when it expired just now.
    pub fn check_watchdog(&mut self, now_ns: u64) -> bool {
        let expired = self.watchdog_ns > 0
            && self.axis_state == AXIS_STATE_CLOSED_LOOP
            && now_ns > self.fed_ns.saturating_add(self.watchdog_ns);
        if expired {
            self.axis_error |= AXIS_ERROR_WATCHDOG_TIMER_EXPIRED;
            self.go_idle();
        }
        expired
    }

    fn go_idle(&mut self) {
        self.axis_state = AXIS_STATE_IDLE;
        self.input_torque_nm = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torque_acts_only_in_closed_loop() {
        let mut d = Drive::new(0, 10.0);
        d.on_message(&Message::SetInputTorque { torque_nm: 1.5 }, 10);
        assert_eq!(d.torque_nm(), 0.0);
        d.on_message(&Message::SetAxisState { state: AXIS_STATE_CLOSED_LOOP }, 20);
        d.on_message(&Message::SetInputTorque { torque_nm: 1.5 }, 30);
        assert_eq!(d.torque_nm(), 1.5);
        d.on_message(&Message::SetAxisState { state: AXIS_STATE_IDLE }, 40);
        assert_eq!(d.torque_nm(), 0.0);
        assert_eq!(d.torque_frames, 2);
    }

    #[test]
    fn the_watchdog_idles_the_axis_until_errors_are_cleared() {
        let mut d = Drive::new(100, 10.0);
        d.on_message(&Message::SetAxisState { state: AXIS_STATE_CLOSED_LOOP }, 0);
        d.on_message(&Message::SetInputTorque { torque_nm: 2.0 }, 50);
        assert!(!d.check_watchdog(150));
        assert!(d.check_watchdog(151));
        assert_eq!(
            (d.torque_nm(), d.axis_state, d.axis_error),
            (0.0, AXIS_STATE_IDLE, AXIS_ERROR_WATCHDOG_TIMER_EXPIRED)
        );
        d.on_message(&Message::SetAxisState { state: AXIS_STATE_CLOSED_LOOP }, 200);
        assert_eq!(d.axis_state, AXIS_STATE_IDLE, "refused while the error stands");
        d.on_message(&Message::ClearErrors, 210);
        d.on_message(&Message::SetAxisState { state: AXIS_STATE_CLOSED_LOOP }, 220);
        assert_eq!(d.axis_state, AXIS_STATE_CLOSED_LOOP);
    }

    #[test]
    fn a_torque_beyond_the_limit_is_clamped_and_counted() {
        let mut d = Drive::new(0, 2.0);
        d.on_message(&Message::SetAxisState { state: AXIS_STATE_CLOSED_LOOP }, 0);
        d.on_message(&Message::SetInputTorque { torque_nm: -7.5 }, 10);
        assert_eq!((d.torque_nm(), d.torque_clamped, d.last_torque_flags), (-2.0, 1, hil_core::safety::CLAMPED));
        d.on_message(&Message::SetInputTorque { torque_nm: 1.25 }, 20);
        assert_eq!((d.torque_nm(), d.torque_clamped, d.last_torque_flags), (1.25, 1, 0));
    }

    #[test]
    fn after_the_emergency_stop_the_axis_stays_idle() {
        let mut d = Drive::new(0, 10.0);
        d.on_message(&Message::SetAxisState { state: AXIS_STATE_CLOSED_LOOP }, 0);
        d.on_message(&Message::SetInputTorque { torque_nm: 1.0 }, 10);
        d.emergency_stop();
        assert_eq!((d.torque_nm(), d.axis_state), (0.0, AXIS_STATE_IDLE));
        d.on_message(&Message::ClearErrors, 20);
        d.on_message(&Message::SetAxisState { state: AXIS_STATE_CLOSED_LOOP }, 30);
        d.on_message(&Message::SetInputTorque { torque_nm: 1.0 }, 40);
        assert_eq!((d.torque_nm(), d.axis_state), (0.0, AXIS_STATE_IDLE));
    }
}
