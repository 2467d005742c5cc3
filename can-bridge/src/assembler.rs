//! The bridge's receive side as a plain struct: frames in, counted, and turned into the
//! state message the controller reads once both encoders have reported.

use crate::bus::Arrival;
use crate::codec::{DecodeError, Message, decode};
use crate::mapping::Mapping;
use hil_core::messages::BusCounters;

/// A state assembled from one encoder pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Assembled {
    /// [y m, y_dot m/s, theta rad, theta_dot rad/s].
    pub state: [f64; 4],
    /// The kernel receive time of the pair's first frame, ns.
    pub first_rx_ns: u64,
}

/// What the cart drive's heartbeat last said.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DriveStatus {
    pub axis_state: u8,
    pub axis_error: u32,
    /// Heartbeats seen.
    pub heartbeats: u64,
}

/// Turns frames into states: every `pairs_per_sample`-th complete pair of encoder estimates
/// (one from the cart drive, one from the pendulum encoder) becomes a state.
pub struct Assembler {
    mapping: Mapping,
    cart_node: u8,
    pendulum_node: u8,
    pairs_per_sample: u64,
    cart: Option<(f32, f32, u64)>,
    pendulum: Option<(f32, f32, u64)>,
    pairs: u64,
    pub counters: BusCounters,
    pub drive: DriveStatus,
}

impl Assembler {
    pub fn new(mapping: Mapping, cart_node: u8, pendulum_node: u8, pairs_per_sample: u64) -> Assembler {
        Assembler {
            mapping,
            cart_node,
            pendulum_node,
            pairs_per_sample: pairs_per_sample.max(1),
            cart: None,
            pendulum: None,
            pairs: 0,
            counters: BusCounters::default(),
            drive: DriveStatus::default(),
        }
    }

    /// Takes one arrival; returns a state when it completes a pair that is due.
    pub fn on_arrival(&mut self, arrival: &Arrival) -> Option<Assembled> {
        let c = &mut self.counters;
        let (id, extended, payload) = arrival.frame.data_or_count(c)?;
        match decode(id, extended, false, payload) {
            Ok((node, Message::EncoderEstimates { pos_rev, vel_rev_s })) if node == self.cart_node => {
                c.used += 1;
                self.cart = Some((pos_rev, vel_rev_s, arrival.rx_ns));
            }
            Ok((node, Message::EncoderEstimates { pos_rev, vel_rev_s })) if node == self.pendulum_node => {
                c.used += 1;
                self.pendulum = Some((pos_rev, vel_rev_s, arrival.rx_ns));
            }
            Ok((node, Message::Heartbeat { axis_error, axis_state })) if node == self.cart_node => {
                c.used += 1;
                self.drive = DriveStatus { axis_state, axis_error, heartbeats: self.drive.heartbeats + 1 };
            }
            Ok((node, Message::Heartbeat { .. })) if node == self.pendulum_node => c.used += 1,
            // Other nodes' traffic, and commands (ours or anyone's): not for us to read.
            Ok(_) | Err(DecodeError::UnknownCommand(_)) => c.unknown_id += 1,
            Err(DecodeError::WrongLength { .. }) => c.wrong_length += 1,
            Err(DecodeError::NonFinite(_)) => c.non_finite += 1,
            Err(DecodeError::ExtendedId | DecodeError::Remote | DecodeError::IdOutOfRange(_)) => c.wrong_format += 1,
        }
        let ((cart_pos, cart_vel, cart_rx), (pend_pos, pend_vel, pend_rx)) = (self.cart?, self.pendulum?);
        self.cart = None;
        self.pendulum = None;
        self.pairs += 1;
        if !(self.pairs - 1).is_multiple_of(self.pairs_per_sample) {
            return None;
        }
        let (y, y_dot) = self.mapping.cart_m(f64::from(cart_pos), f64::from(cart_vel));
        let (theta, theta_dot) = self.mapping.pendulum_rad(f64::from(pend_pos), f64::from(pend_vel));
        Some(Assembled { state: [y, y_dot, theta, theta_dot], first_rx_ns: cart_rx.min(pend_rx) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::Received;
    use crate::codec::{CMD_GET_ENCODER_ESTIMATES, encode, frame_id};

    fn data(frame: crate::codec::Frame, rx_ns: u64) -> Arrival {
        Arrival {
            frame: Received::Data { id: u32::from(frame.id), extended: false, len: frame.len, data: frame.data },
            rx_ns,
            read_ns: rx_ns + 1,
        }
    }

    fn mapping() -> Mapping {
        Mapping { pulley_radius_m: 0.01, cart_zero_rev: 1.0, pendulum_zero_rev: 0.25, pendulum_cpr: 0 }
    }

    #[test]
    fn a_pair_of_estimates_becomes_the_state_in_si_units() {
        let mut a = Assembler::new(mapping(), 0, 1, 1);
        let cart = encode(0, &Message::EncoderEstimates { pos_rev: 2.0, vel_rev_s: -0.5 });
        let pend = encode(1, &Message::EncoderEstimates { pos_rev: 0.375, vel_rev_s: 0.125 });
        assert_eq!(a.on_arrival(&data(cart, 100)), None);
        let s = a.on_arrival(&data(pend, 150)).expect("pair complete");
        let tau = std::f64::consts::TAU;
        let expect = [tau * 0.01, -0.5 * tau * 0.01, 0.125 * tau, 0.125 * tau];
        for (got, want) in s.state.iter().zip(expect) {
            assert!((got - want).abs() < 1e-7, "{:?} vs {expect:?}", s.state);
        }
        assert_eq!(s.first_rx_ns, 100);
        assert_eq!(a.counters.used, 2);
    }

    #[test]
    fn only_every_nth_pair_is_published() {
        let mut a = Assembler::new(mapping(), 0, 1, 3);
        let cart = encode(0, &Message::EncoderEstimates { pos_rev: 1.0, vel_rev_s: 0.0 });
        let pend = encode(1, &Message::EncoderEstimates { pos_rev: 0.25, vel_rev_s: 0.0 });
        let published: Vec<bool> = (0..7)
            .map(|i| {
                a.on_arrival(&data(cart, i));
                a.on_arrival(&data(pend, i)).is_some()
            })
            .collect();
        assert_eq!(published, [true, false, false, true, false, false, true]);
    }

    #[test]
    fn unusable_frames_are_counted_by_reason_and_never_complete_a_pair() {
        let mut a = Assembler::new(mapping(), 0, 1, 1);
        let estimates = frame_id(1, CMD_GET_ENCODER_ESTIMATES) as u32;
        let nan = f32::NAN.to_le_bytes();
        let mut frames = vec![
            Received::Data { id: estimates, extended: false, len: 3, data: [0; 8] },
            Received::Data {
                id: estimates,
                extended: false,
                len: 8,
                data: [nan[0], nan[1], nan[2], nan[3], 0, 0, 0, 0],
            },
            Received::Data { id: 0x7FF, extended: false, len: 8, data: [0; 8] },
            Received::Data { id: estimates, extended: true, len: 8, data: [0; 8] },
            Received::Remote { id: estimates },
            Received::Error { bus_off: true },
        ];
        // Someone else's estimates (node 5) are not ours either.
        let other = encode(5, &Message::EncoderEstimates { pos_rev: 0.0, vel_rev_s: 0.0 });
        frames.push(Received::Data { id: u32::from(other.id), extended: false, len: 8, data: other.data });
        a.on_arrival(&data(encode(0, &Message::EncoderEstimates { pos_rev: 1.0, vel_rev_s: 0.0 }), 1));
        for frame in frames {
            assert_eq!(a.on_arrival(&Arrival { frame, rx_ns: 2, read_ns: 3 }), None);
        }
        let c = a.counters;
        assert_eq!(
            (c.used, c.wrong_length, c.non_finite, c.unknown_id, c.wrong_format, c.error_frames, c.bus_off),
            (1, 1, 1, 2, 2, 1, 1)
        );
    }
}
