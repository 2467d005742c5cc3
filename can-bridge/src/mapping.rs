//! The mechanical mapping between the cart-pole and what the drives speak: cart force <-> motor
//! torque through the pulley, cart travel <-> motor revolutions, pendulum angle <-> encoder
//! revolutions (with the encoder's resolution and zero offset).

use hil_core::config::CanConfig;
use std::f64::consts::TAU;

/// The `[can]` mapping as numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mapping {
    /// Pulley radius, m.
    pub pulley_radius_m: f64,
    /// Cart drive position at y = 0, rev.
    pub cart_zero_rev: f64,
    /// Pendulum encoder position at θ = 0, rev.
    pub pendulum_zero_rev: f64,
    /// Pendulum encoder counts per revolution (0: unquantized).
    pub pendulum_cpr: u32,
}

impl Mapping {
    pub fn new(can: &CanConfig) -> Mapping {
        Mapping {
            pulley_radius_m: can.pulley_radius_m,
            cart_zero_rev: can.cart_zero_rev,
            pendulum_zero_rev: can.pendulum_zero_rev,
            pendulum_cpr: can.pendulum_cpr as u32,
        }
    }

    /// Motor torque for a cart force, N m.
    pub fn torque_nm(&self, force_n: f64) -> f64 {
        force_n * self.pulley_radius_m
    }

    /// Cart force for a motor torque, N.
    pub fn force_n(&self, torque_nm: f64) -> f64 {
        torque_nm / self.pulley_radius_m
    }

    /// The cart drive's (position rev, velocity rev/s) for (y m, y_dot m/s).
    pub fn cart_rev(&self, y_m: f64, y_dot_mps: f64) -> (f64, f64) {
        let per_rev_m = TAU * self.pulley_radius_m;
        (self.cart_zero_rev + y_m / per_rev_m, y_dot_mps / per_rev_m)
    }

    /// (y m, y_dot m/s) for the cart drive's (position rev, velocity rev/s).
    pub fn cart_m(&self, pos_rev: f64, vel_rev_s: f64) -> (f64, f64) {
        let per_rev_m = TAU * self.pulley_radius_m;
        ((pos_rev - self.cart_zero_rev) * per_rev_m, vel_rev_s * per_rev_m)
    }

    /// The pendulum encoder's (position rev, quantized to its counts, velocity rev/s).
    pub fn pendulum_rev(&self, theta_rad: f64, theta_dot_radps: f64) -> (f64, f64) {
        let mut turns = theta_rad / TAU;
        if self.pendulum_cpr > 0 {
            let cpr = f64::from(self.pendulum_cpr);
            turns = (turns * cpr).round() / cpr;
        }
        (self.pendulum_zero_rev + turns, theta_dot_radps / TAU)
    }

    /// (θ rad, θ_dot rad/s) for the pendulum encoder's (position rev, velocity rev/s).
    pub fn pendulum_rad(&self, pos_rev: f64, vel_rev_s: f64) -> (f64, f64) {
        ((pos_rev - self.pendulum_zero_rev) * TAU, vel_rev_s * TAU)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mapping(cpr: u32) -> Mapping {
        Mapping { pulley_radius_m: 0.01, cart_zero_rev: 3.25, pendulum_zero_rev: -0.5, pendulum_cpr: cpr }
    }

    #[test]
    fn one_revolution_moves_the_cart_by_the_pulley_circumference() {
        let m = mapping(0);
        let (pos, vel) = m.cart_rev(TAU * 0.01, -TAU * 0.01);
        assert!((pos - 4.25).abs() < 1e-12 && (vel + 1.0).abs() < 1e-12);
        let (y, y_dot) = m.cart_m(pos, vel);
        assert!((y - TAU * 0.01).abs() < 1e-12 && (y_dot + TAU * 0.01).abs() < 1e-12);
        // Torque = force x radius: 100 N on a 1 cm pulley is 1 N m.
        assert!((m.torque_nm(100.0) - 1.0).abs() < 1e-12 && (m.force_n(1.0) - 100.0).abs() < 1e-9);
    }

    #[test]
    fn the_pendulum_angle_is_quantized_to_the_encoder_counts() {
        let m = mapping(8192);
        let step = TAU / 8192.0;
        for theta in [0.0, 0.3 * step, 0.6 * step, 0.2, -0.8] {
            let (pos, _) = m.pendulum_rev(theta, 0.0);
            let (back, _) = m.pendulum_rad(pos, 0.0);
            assert!((back - theta).abs() <= step / 2.0 + 1e-12, "{theta} -> {back}");
            let counts = (pos + 0.5) * 8192.0;
            assert!((counts - counts.round()).abs() < 1e-6, "{counts} is not a whole count");
        }
        let (pos, _) = mapping(0).pendulum_rev(0.3 * step, 0.0);
        assert!(((pos + 0.5) * TAU - 0.3 * step).abs() < 1e-12);
    }
}
