//! What an actuator accepts from a controller: a finite force within ±u_max_n, nothing else.
//! plant-proc (the shared-memory actuator) and can-bridge (before a torque frame) both apply it.

/// The force was beyond ±u_max_n and was clamped to it.
pub const CLAMPED: u32 = 1;
/// The force was NaN or infinite and was replaced by zero.
pub const NON_FINITE: u32 = 2;
/// No answer came for `force_timeout_s`: zero force from then on.
pub const TIMED_OUT: u32 = 4;
/// hil-bench commanded the safe state: zero force from then on.
pub const SAFE_STATE: u32 = 8;

/// The force an actuator may apply for `force_n`, and why it differs (flags above, 0 if not).
pub fn safe_force_n(force_n: f64, u_max_n: f64) -> (f64, u32) {
    if !force_n.is_finite() {
        (0.0, NON_FINITE)
    } else if force_n.abs() > u_max_n {
        (force_n.clamp(-u_max_n, u_max_n), CLAMPED)
    } else {
        (force_n, 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finite_forces_within_the_limit_pass_unchanged_and_others_are_made_safe() {
        assert_eq!(safe_force_n(12.5, 50.0), (12.5, 0));
        assert_eq!(safe_force_n(-50.0, 50.0), (-50.0, 0));
        assert_eq!(safe_force_n(1e9, 50.0), (50.0, CLAMPED));
        assert_eq!(safe_force_n(-73.0, 50.0), (-50.0, CLAMPED));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(safe_force_n(bad, 50.0), (0.0, NON_FINITE));
        }
        // The bits of an allowed force are kept (the lockstep run equals sim to the last bit).
        let f = 0.1 + 0.2;
        assert_eq!(safe_force_n(f, 50.0).0.to_bits(), f.to_bits());
    }
}
