//! Equations of motion: Eqs. (6), (7), (9), (10) of the paper, solved for the accelerations.

use hil_core::{PlantConfig, PlantModel};

/// [y m, y_dot m/s, theta rad, theta_dot rad/s]; theta = 0 is upright, positive anticlockwise.
pub type State = [f64; 4];

/// The forces of friction and the rail's normal force at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Friction {
    /// Coulomb friction on the cart along y, N (opposes the cart's velocity).
    pub coulomb_n: f64,
    /// Viscous friction on the cart along y, N.
    pub viscous_n: f64,
    /// Normal force of the rail on the cart, N (Eq. 6).
    pub normal_n: f64,
}

/// The state's time derivative and the friction forces behind it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Derivative {
    pub dx: State,
    pub friction: Friction,
}

/// Physical parameters in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantParams {
    /// Equations of motion.
    pub model: PlantModel,
    /// Cart mass M, kg.
    pub cart_mass_kg: f64,
    /// Pendulum mass m, kg.
    pub pole_mass_kg: f64,
    /// Half pendulum length L, m.
    pub half_length_m: f64,
    /// Gravity g, m/s^2.
    pub gravity_mps2: f64,
    /// Coulomb coefficient μ.
    pub mu: f64,
    /// Viscous cart friction c_M, N s/m.
    pub cart_viscous_ns_per_m: f64,
    /// Hinge damping c_m, N m s/rad.
    pub hinge_damping_nms_per_rad: f64,
    /// Coulomb dead band v_0, m/s.
    pub v0_mps: f64,
    /// End of the Coulomb ramp v_c, m/s.
    pub vc_mps: f64,
    /// End stops at y = ±rail_half_length_m, m; 0: no rail.
    pub rail_half_length_m: f64,
}

/// How the cart moves during an integrator step: held for the whole step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mode {
    /// Viscous friction acts (f_v of Fig. 3: |y_dot| >= v_c).
    pub viscous: bool,
    /// The cart is held at an end stop: +1 at +rail, -1 at -rail, 0 free.
    pub stop: i8,
}

/// f_c of the paper's Fig. 2 (DESIGN.md erratum 4): 0 inside ±v_0, a linear ramp to ±1 at ±v_c.
pub fn coulomb_coefficient(v_mps: f64, v0_mps: f64, vc_mps: f64) -> f64 {
    let speed = v_mps.abs();
    let magnitude = if speed <= v0_mps {
        return 0.0;
    } else if speed < vc_mps {
        (speed - v0_mps) / (vc_mps - v0_mps)
    } else {
        1.0
    };
    magnitude.copysign(v_mps)
}

/// f_v of the paper's Fig. 3: viscous friction acts only at |v| >= v_c.
pub fn viscous_coefficient(v_mps: f64, vc_mps: f64) -> f64 {
    if v_mps.abs() >= vc_mps { 1.0 } else { 0.0 }
}

impl PlantParams {
    pub fn from_config(c: &PlantConfig) -> PlantParams {
        PlantParams {
            model: c.model,
            cart_mass_kg: c.cart_mass_kg,
            pole_mass_kg: c.pole_mass_kg,
            half_length_m: c.half_length_m,
            gravity_mps2: c.gravity_mps2,
            mu: c.mu,
            cart_viscous_ns_per_m: c.cart_viscous_ns_per_m,
            hinge_damping_nms_per_rad: c.hinge_damping_nms_per_rad,
            v0_mps: c.v0_mps,
            vc_mps: c.vc_mps,
            rail_half_length_m: c.rail_half_length_m,
        }
    }

    /// The mode of state `x`: viscous friction on or off, and whether the cart is held at an end
    /// stop: it is there and moving, or (at rest) pushed, outward with force `u_n`.
    pub fn mode(&self, x: &State, u_n: f64) -> Mode {
        let viscous = self.viscous_engaged(x);
        let rail = self.rail_half_length_m;
        if rail <= 0.0 || x[0].abs() < rail {
            return Mode { viscous, stop: 0 };
        }
        let side = x[0].signum();
        let outward =
            x[1] * side > 0.0 || (x[1] == 0.0 && self.derivative_in_mode(x, u_n, viscous).dx[1] * side >= 0.0);
        Mode { viscous, stop: if outward { side as i8 } else { 0 } }
    }

    /// The state derivative in `mode`: the free cart-pole, or, held at a stop, the pendulum
    /// swinging on a fixed pivot (ÿ = 0 in Eq. 9).
    pub fn derivative_held(&self, x: &State, u_n: f64, mode: Mode) -> Derivative {
        if mode.stop == 0 {
            return self.derivative_in_mode(x, u_n, mode.viscous);
        }
        let [_, _, theta, theta_dot] = *x;
        let (m, l, g) = (self.pole_mass_kg, self.half_length_m, self.gravity_mps2);
        let pendulum_rhs = g * theta.sin() - self.hinge_damping_nms_per_rad * theta_dot / (m * l);
        let theta_ddot = 3.0 * pendulum_rhs / (4.0 * l);
        let normal_n =
            (self.cart_mass_kg + m) * g - m * l * (theta_dot * theta_dot * theta.cos() + theta_ddot * theta.sin());
        Derivative { dx: [0.0, 0.0, theta_dot, theta_ddot], friction: Friction { normal_n, ..Friction::default() } }
    }

    /// How far `x` lies past an end stop, m (negative inside the rail; -inf without one).
    pub fn past_stop_m(&self, x: &State) -> f64 {
        if self.rail_half_length_m > 0.0 { x[0].abs() - self.rail_half_length_m } else { f64::NEG_INFINITY }
    }

    /// The cart reaching an end stop: an inelastic impact. The cart is put at the stop and
    /// stopped; the impulse acts on y alone, so the pendulum's generalized momentum
    /// p_θ = m L cos θ ẏ + 4/3 m L² θ̇ is kept: θ̇ gains 3 cos θ ẏ / (4 L).
    pub fn impact(&self, x: &mut State) {
        let side = x[0].signum();
        x[0] = side * self.rail_half_length_m;
        if x[1] * side > 0.0 {
            x[3] += 3.0 * x[2].cos() * x[1] / (4.0 * self.half_length_m);
            x[1] = 0.0;
        }
    }

    /// The state derivative with force `u_n` on the cart.
    ///
    /// Eq. (10) (cart) and Eq. (9) (pendulum, with J = m L^2 / 3) are linear in the two
    /// accelerations; Cramer's rule solves them, as Eq. (11) does. The Coulomb force is
    /// μ |F_N| f_c: the "lagrange" model takes the normal force's sign into account (a rail that
    /// holds the cart down as well as up); "paper" uses F_N as printed.
    pub fn derivative(&self, x: &State, u_n: f64) -> Derivative {
        self.derivative_in_mode(x, u_n, self.viscous_engaged(x))
    }

    /// Whether viscous friction acts in state `x` (f_v of Fig. 3: |y_dot| >= v_c).
    pub fn viscous_engaged(&self, x: &State) -> bool {
        viscous_coefficient(x[1], self.vc_mps) == 1.0
    }

    /// The state derivative with viscous friction on or off as given, whatever the velocity
    /// (the integrator holds that switch for a whole step).
    pub fn derivative_in_mode(&self, x: &State, u_n: f64, viscous: bool) -> Derivative {
        let [_, y_dot, theta, theta_dot] = *x;
        let (big_m, m, l, g) = (self.cart_mass_kg, self.pole_mass_kg, self.half_length_m, self.gravity_mps2);
        let total_mass = big_m + m;
        let (sin, cos) = theta.sin_cos();
        let fc = coulomb_coefficient(y_dot, self.v0_mps, self.vc_mps);
        let viscous_n = if viscous { -self.cart_viscous_ns_per_m * y_dot } else { 0.0 };

        // Pendulum: cos θ ÿ + 4L/3 θ̈ = g sin θ - c_m θ̇ / (m L)  [+ ẏ θ̇ sin θ in the paper's Eq. (9)].
        let mut pendulum_rhs = g * sin - self.hinge_damping_nms_per_rad * theta_dot / (m * l);
        if self.model == PlantModel::Paper {
            pendulum_rhs += y_dot * theta_dot * sin;
        }
        let theta_dot_sq = theta_dot * theta_dot;
        let solve = |normal_sign: f64| {
            let mu_fc = normal_sign * self.mu * fc;
            // Cart, Eq. (10): a11 ÿ + a12 θ̈ = cart_rhs.
            let a11 = total_mass;
            let a12 = m * l * (cos - mu_fc * sin);
            let cart_rhs =
                u_n + viscous_n - mu_fc * (total_mass * g - m * l * theta_dot_sq * cos) + m * l * theta_dot_sq * sin;
            let (a21, a22) = (cos, 4.0 * l / 3.0);
            let det = a11 * a22 - a12 * a21;
            let y_ddot = (cart_rhs * a22 - a12 * pendulum_rhs) / det;
            let theta_ddot = (a11 * pendulum_rhs - a21 * cart_rhs) / det;
            let normal_n = total_mass * g - m * l * (theta_dot_sq * cos + theta_ddot * sin);
            (y_ddot, theta_ddot, normal_n, -mu_fc * normal_n)
        };
        let mut solution = solve(1.0);
        if self.model == PlantModel::Lagrange && solution.2 < 0.0 && fc != 0.0 {
            let lifted = solve(-1.0);
            if lifted.2 <= 0.0 {
                solution = lifted;
            }
        }
        let (y_ddot, theta_ddot, normal_n, coulomb_n) = solution;
        Derivative { dx: [y_dot, y_ddot, theta_dot, theta_ddot], friction: Friction { coulomb_n, viscous_n, normal_n } }
    }

    /// Kinetic plus potential energy, J (potential zero at theta = π/2).
    pub fn energy_j(&self, x: &State) -> f64 {
        let [_, y_dot, theta, theta_dot] = *x;
        let (big_m, m, l, g) = (self.cart_mass_kg, self.pole_mass_kg, self.half_length_m, self.gravity_mps2);
        let kinetic = 0.5 * (big_m + m) * y_dot * y_dot
            + m * l * theta.cos() * y_dot * theta_dot
            + (2.0 / 3.0) * m * l * l * theta_dot * theta_dot;
        kinetic + m * g * l * theta.cos()
    }
}
