//! The TOML configuration: the embedded default (the paper's Tables 1 and 2), layered with a user
//! file and `--set table.key=value` overrides, then checked key by key.
//!
//! Layering works on TOML tables, so a partial file is fine and every key of the schema has a
//! value. Every key the default does not have is unknown; a value whose type differs from the
//! default's is refused before anything is deserialized, so errors always name the key.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// The embedded default configuration.
pub const DEFAULT_TOML: &str = include_str!("default.toml");

/// Which equations of motion the plant integrates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlantModel {
    /// The corrected Lagrange equations: energy-conserving without friction (DESIGN.md erratum 1).
    Lagrange,
    /// Eq. (11) as printed, with its spurious m L y' theta' sin(theta) term.
    Paper,
}

/// How the MPC treats the output constraints |y| <= y_max, |theta| <= theta_max.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputConstraints {
    /// The paper: enforced while the QP is feasible, dropped for a step when it is not.
    Drop,
    /// Slack variables, penalised by `slack_weight`, keep the QP always feasible.
    Soft,
    /// Only the input and rate constraints.
    Off,
}

/// Which solver the MPC's constrained QPs go to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QpSolver {
    /// The dense dual active-set method (Goldfarb-Idnani), Clarabel when it fails.
    ActiveSet,
    /// Clarabel's interior-point method.
    Clarabel,
}

/// `[plant]`: the cart-pole and its friction (the paper's Table 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// Equations of motion.
    pub model: PlantModel,
    /// Cart mass M, kg.
    pub cart_mass_kg: f64,
    /// Pendulum mass m, kg.
    pub pole_mass_kg: f64,
    /// Half the pendulum length, L = l/2, m (the centre of mass; J = m L^2 / 3).
    pub half_length_m: f64,
    /// Gravitational acceleration g, m/s^2.
    pub gravity_mps2: f64,
    /// Coulomb friction coefficient between cart and rail, dimensionless.
    pub mu: f64,
    /// Viscous cart friction c_M, N s/m.
    pub cart_viscous_ns_per_m: f64,
    /// Hinge damping c_m, N m s/rad.
    pub hinge_damping_nms_per_rad: f64,
    /// Speed below which Coulomb friction is zero (v_0), m/s.
    pub v0_mps: f64,
    /// Speed above which Coulomb friction is fully developed and viscous friction acts (v_c), m/s.
    pub vc_mps: f64,
    /// Initial state [y m, y_dot m/s, theta rad, theta_dot rad/s].
    pub x0: [f64; 4],
    /// The rail's end stops at y = ±rail_half_length_m, m; 0 means no rail (the cart goes anywhere).
    pub rail_half_length_m: f64,
    /// Integrator relative tolerance per state component, dimensionless.
    pub integrator_rtol: f64,
    /// Integrator absolute tolerance per state component, in the component's unit.
    pub integrator_atol: f64,
}

/// `[mpc]`: the linear MPC (the paper's Table 2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcConfig {
    /// Prediction horizon N_p, samples.
    pub np: usize,
    /// Control horizon N_c, samples (N_c <= N_p).
    pub nc: usize,
    /// Control period, s.
    pub dt_s: f64,
    /// Force limit |u| <= u_max, N.
    pub u_max_n: f64,
    /// Force change limit per sample |Δu| <= Δu_max, N.
    pub du_max_n: f64,
    /// Cart position limit |y| <= y_max, m.
    pub y_max_m: f64,
    /// Pendulum angle limit |theta| <= theta_max, rad.
    pub theta_max_rad: f64,
    /// Weight ω1 on y^2, 1/m^2.
    pub w_y: f64,
    /// Weight ω2 on theta^2, 1/rad^2.
    pub w_theta: f64,
    /// Weight ω3 on Δu^2, 1/N^2.
    pub w_du: f64,
    /// Output-constraint policy.
    pub output_constraints: OutputConstraints,
    /// Quadratic penalty on each output slack (policy "soft"), per unit of slack squared.
    pub slack_weight: f64,
    /// The solver of the steps where a constraint binds.
    pub qp_solver: QpSolver,
}

/// Which controller closes the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// The paper's linear MPC.
    Mpc,
    /// A linear-quadratic regulator on the plant linearized with its viscous friction.
    Lqr,
    /// No controller: zero force on every sample (open loop, for checks).
    None,
    /// A controller on the CAN bus (`hil-bench run --mode can` only): a board, or a program
    /// standing in for one, that engages the cart drive and answers the encoder estimates with
    /// Set_Input_Torque frames; hil-bench starts no controller process of its own.
    Bus,
    /// A controller on another computer (`hil-bench run` and `hil-bench join` there): remote-link
    /// carries the run's services over Zenoh (`[remote]`).
    Remote,
}

/// `[controller]`: what answers the plant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// The controller: "mpc", "lqr", "none", "bus" (a board on the CAN bus, `run --mode can`) or
    /// "remote" (on another computer, `[remote]`).
    pub kind: ControllerKind,
    /// LQR state weights on y (1/m^2), y_dot (s^2/m^2), theta (1/rad^2), theta_dot (s^2/rad^2).
    pub lqr_q: [f64; 4],
    /// LQR weight on the force, 1/N^2.
    pub lqr_r: f64,
}

/// How a process waits for its next message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WaitStrategy {
    /// Sleep on an iceoryx2 event until the sender wakes us.
    Block,
    /// Poll without sleeping (a whole CPU).
    Spin,
    /// Sleep until shortly before the message is due, then poll; block if it is late.
    Predictive,
}

/// `[run]`: how long a run lasts, when a force is late, and the real-time knobs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Simulated (sim) or wall-clock (run) duration, s.
    pub duration_s: f64,
    /// A force must reach the actuator this long after its state was sampled, µs.
    pub deadline_us: f64,
    /// The shared-memory plant zeroes the force, for the rest of the run, when no answer came
    /// this long (as a drive's watchdog does; the CAN loop has `can.force_timeout_s`), s; looked
    /// at each sample's deadline, so it latches within one period past this.
    pub force_timeout_s: f64,
    /// A force timeout that latched zero force (the plant's, or can-bridge's on the CAN loop)
    /// ends the run at that sample as a failure, "actuator off", exit 1; false: the run goes on
    /// under zero force to its end (answers then are counted as misses, cause "actuator off").
    pub force_timeout_fails: bool,
    /// How plant-proc and controller-proc wait for messages.
    pub wait: WaitStrategy,
    /// Predictive: wake this long before a message is due, then poll, µs.
    pub predictive_margin_us: f64,
    /// Predictive: poll at most this long before falling back to blocking, µs.
    pub predictive_spin_us: f64,
    /// Pin plant-proc and controller-proc to `plant_cpu` and `controller_cpu`.
    pub pin_cpus: bool,
    /// CPU for plant-proc (with `pin_cpus`).
    pub plant_cpu: usize,
    /// CPU for controller-proc (with `pin_cpus`).
    pub controller_cpu: usize,
    /// SCHED_FIFO priority for both processes, 1..=99; 0 leaves the default scheduler.
    pub fifo_priority: usize,
    /// Lock the processes' memory (mlockall) so page faults cannot stall the loop.
    pub lock_memory: bool,
    /// Timer slack of both processes, ns (Linux's default 50 µs delays every wake-up).
    pub timer_slack_ns: usize,
    /// Keep each process's CPU from going idle: a SCHED_IDLE thread beside it spins whenever
    /// the process sleeps, and gives way the moment it wakes. On a virtual machine an idle CPU
    /// halts and the hypervisor deschedules it, which makes wake-ups late by hundreds of µs.
    /// Costs a whole CPU per process (at the lowest priority).
    pub keep_cpu_awake: bool,
    /// |theta| beyond this is "pendulum fell" (an event of every report), rad.
    pub fall_angle_rad: f64,
    /// At the fall the plant applies zero force (the safe state) and the run ends a few samples
    /// later, as a rig's operator would stop it.
    pub stop_on_fall: bool,
    /// How long hil-bench waits for every process (an external controller too) to connect, s.
    pub connect_timeout_s: f64,
    /// In lockstep, how long the run waits for the controller's answer to one sample before it
    /// fails naming the sample (lockstep has no deadline: without this a silent controller hangs
    /// it), s.
    pub lockstep_timeout_s: f64,
    /// The length of each interval of a run's .hlog files (latency over time), s.
    pub hlog_interval_s: f64,
}

/// `[can]`: the CAN loop (ODrive CAN Simple): the bus, the nodes, the mechanical mapping between
/// the cart-pole and the drive's revolutions and torque, and the timeouts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanConfig {
    /// SocketCAN interface, e.g. "vcan0" or "can0".
    pub interface: String,
    /// CAN Simple node id of the cart's motor drive, 0..=63.
    pub cart_node_id: usize,
    /// CAN Simple node id of the pendulum's encoder, 0..=63.
    pub pendulum_node_id: usize,
    /// Rate at which both nodes send Get_Encoder_Estimates, Hz; a whole multiple of the control
    /// rate 1/mpc.dt_s (the bridge publishes every n-th pair); 0 means the control rate.
    pub encoder_rate_hz: f64,
    /// Radius of the pulley that turns motor torque into cart force, m (F = τ / r; y = 2π r rev).
    pub pulley_radius_m: f64,
    /// The cart drive's position at y = 0, rev.
    pub cart_zero_rev: f64,
    /// The pendulum encoder's position with the pendulum upright (θ = 0), rev.
    pub pendulum_zero_rev: f64,
    /// Counts per revolution of the pendulum encoder: the emulator reports positions in steps of
    /// 1/cpr rev, as a real encoder does; 0 reports them unquantized.
    pub pendulum_cpr: usize,
    /// The bridge zeroes the torque and idles the drive when no force answers a state this long, s.
    pub force_timeout_s: f64,
    /// The drive (and the emulator) zero the torque and go idle when no torque command came this
    /// long, s (ODrive's axis watchdog).
    pub watchdog_timeout_s: f64,
    /// The emulator's Heartbeat period, s.
    pub heartbeat_period_s: f64,
    /// CPU for can-bridge (with `run.pin_cpus`).
    pub bridge_cpu: usize,
}

/// `[remote]`: a controller on another computer, its run's services carried over Zenoh by
/// remote-link (`hil-bench run --controller remote`, `hil-bench join` on the target).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RemoteConfig {
    /// The Zenoh endpoint the bench listens on for a target, e.g. "tcp/192.168.1.10:7447"
    /// ("" until set: no default listens on every interface).
    pub listen: String,
    /// What a target must present to join ("" : hil-bench makes one for the run and prints it).
    pub token: String,
    /// CPU for the bench's remote-link (with `run.pin_cpus`); `run.controller_cpu` unless set.
    pub link_cpu: usize,
    /// With a `tls/` endpoint: the PEM certificate the bench presents to the target ("": none).
    pub tls_certificate: String,
    /// With a `tls/` endpoint: that certificate's PEM private key ("": none).
    pub tls_private_key: String,
}

impl RemoteConfig {
    /// Why `endpoint` is not a Zenoh endpoint the link can use (`tcp/HOST:PORT`,
    /// `udp/HOST:PORT`, or `tls/HOST:PORT` with remote-link built with its `tls` feature).
    pub fn endpoint_problem(endpoint: &str) -> Option<String> {
        let Some((protocol, address)) =
            endpoint.split_once('/').filter(|(proto, _)| matches!(*proto, "tcp" | "udp" | "tls"))
        else {
            return Some(
                "tcp/HOST:PORT, udp/HOST:PORT or tls/HOST:PORT, e.g. \"tcp/192.168.1.10:7447\" (the link speaks Zenoh over TCP, UDP or TLS)"
                    .into(),
            );
        };
        // Zenoh's reliable UDP is its QUIC, left out of the build: say so here, not at the join.
        if protocol == "udp" && address.contains('#') {
            return Some("udp/HOST:PORT with no metadata (reliable UDP is Zenoh's QUIC, not built: use tcp/)".into());
        }
        let port_ok = address
            .rsplit_once(':')
            .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok_and(|p| p > 0));
        (!port_ok || address.contains(char::is_whitespace)).then(|| {
            format!("a HOST:PORT after {:?}, the port 1..=65535, e.g. \"tcp/192.168.1.10:7447\"", &endpoint[..4])
        })
    }

    /// Why `token` cannot be a join token (it travels as a query parameter).
    pub fn token_problem(token: &str) -> Option<&'static str> {
        let ok = token.len() <= 128
            && token.chars().all(|c| c.is_ascii_graphic() && !matches!(c, '&' | ';' | '=' | '#' | '?'));
        (!ok).then_some("up to 128 printable ASCII characters other than & ; = # ?")
    }
}

impl CanConfig {
    /// Encoder pairs per control period (>= 1).
    pub fn pairs_per_sample(&self, dt_s: f64) -> u64 {
        if self.encoder_rate_hz == 0.0 { 1 } else { (self.encoder_rate_hz * dt_s).round().max(1.0) as u64 }
    }
}

/// The whole configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub plant: PlantConfig,
    pub mpc: MpcConfig,
    pub controller: ControllerConfig,
    pub run: RunConfig,
    pub can: CanConfig,
    pub remote: RemoteConfig,
}

/// A configuration that cannot be used; every variant names where the problem is.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read configuration file {path}: {message}")]
    Io { path: String, message: String },
    #[error("{origin}: not valid TOML: {message}")]
    Syntax { origin: String, message: String },
    #[error("{origin}: unknown key `{key}` (known: {known})")]
    UnknownKey { origin: String, key: String, known: String },
    #[error("{origin}: `{key}` = {value} has the wrong type: expected {expected}")]
    WrongType { origin: String, key: String, value: String, expected: String },
    #[error("`{key}` = {value} is out of range: allowed {allowed}")]
    OutOfRange { key: String, value: String, allowed: String },
    #[error("--set {arg}: expected table.key=value, e.g. --set mpc.np=20")]
    BadSet { arg: String },
}

/// The values a string-valued key may take.
const ENUM_KEYS: &[(&str, &str, &[&str])] = &[
    ("plant", "model", &["lagrange", "paper"]),
    ("mpc", "output_constraints", &["drop", "soft", "off"]),
    ("mpc", "qp_solver", &["active-set", "clarabel"]),
    ("run", "wait", &["block", "spin", "predictive"]),
    ("controller", "kind", &["mpc", "lqr", "none", "bus", "remote"]),
];

impl Default for Config {
    fn default() -> Self {
        Config::load(None, &[]).expect("the embedded default configuration is valid")
    }
}

impl Config {
    /// The embedded default, overridden by `file` (if any), then by each `table.key=value` in
    /// `sets`, in order; then validated.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<Config, ConfigError> {
        Ok(Config::load_noting_keys(file, sets)?.0)
    }

    /// As [`Config::load`], with the keys the file and the sets gave (`table.key`): the ones
    /// [`Config::to_editable_toml_string`] keeps as keys even when they equal a derived value.
    pub fn load_noting_keys(file: Option<&Path>, sets: &[String]) -> Result<(Config, SetKeys), ConfigError> {
        let text = file
            .map(|path| {
                read_limited(path, MAX_FILE_BYTES)
                    .map(|text| (text, path.display().to_string()))
                    .map_err(|message| ConfigError::Io { path: path.display().to_string(), message })
            })
            .transpose()?;
        Config::from_text_noting_keys(text.as_ref().map(|(text, origin)| (text.as_str(), origin.as_str())), sets)
    }

    /// As [`Config::load_noting_keys`], the file's `(text, origin)` given (a preset's).
    pub fn from_text_noting_keys(
        text: Option<(&str, &str)>,
        sets: &[String],
    ) -> Result<(Config, SetKeys), ConfigError> {
        let mut layered = Layered::default_layer();
        if let Some((text, origin)) = text {
            layered.overlay_text(text, origin)?;
        }
        for arg in sets {
            layered.overlay_set(arg)?;
        }
        let set_keys = layered.explicit.clone();
        Ok((layered.finish()?, set_keys))
    }

    /// Parses a TOML text over the default and validates it (the text may be partial).
    pub fn from_toml_str(text: &str) -> Result<Config, ConfigError> {
        let mut layered = Layered::default_layer();
        layered.overlay_text(text, "configuration")?;
        layered.finish()
    }

    /// This configuration with `table.key=value` overrides applied, validated. A key that
    /// follows the control period and holds its derived value keeps following it.
    pub fn with_sets(&self, sets: &[String]) -> Result<Config, ConfigError> {
        let mut layered = Layered::default_layer();
        let mut own: toml::Table = self.to_toml_string().parse().expect("the configuration is valid TOML");
        for (table, keys) in own.iter_mut() {
            if let toml::Value::Table(keys) = keys {
                // Only a derived key that holds its derived value is left out (so that it keeps
                // following); every other key, of whatever type, is kept.
                keys.retain(|key, value| {
                    derived_default(table, key, self.mpc.dt_s).is_none_or(|derived| value.as_float() != Some(derived))
                });
            }
        }
        layered.overlay_text(&own.to_string(), "configuration")?;
        for arg in sets {
            layered.overlay_set(arg)?;
        }
        layered.finish()
    }

    /// The configuration as TOML text, loadable by `Config::load`.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("the configuration serializes to TOML")
    }

    /// As [`Config::to_toml_string`], for a person to keep and edit (`hil-bench config`): a key
    /// that follows `mpc.dt_s`, holds the value it follows to and is not in `set_keys` (the keys
    /// a file or a `--set` gave, [`Config::load_noting_keys`]) is written as a comment saying so,
    /// so that the saved file run with another period keeps following it; one set, to whatever
    /// value, is written as a key. Loading the file gives this configuration again.
    pub fn to_editable_toml_string(&self, set_keys: &SetKeys) -> String {
        let mut out = String::new();
        let mut section = String::new();
        for line in self.to_toml_string().lines() {
            if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                section = name.to_string();
            }
            let follows = line.split_once(" = ").and_then(|(key, value)| {
                let derived = derived_default(&section, key, self.mpc.dt_s)?;
                let set = set_keys.contains(&format!("{section}.{key}"));
                (!set && value.parse::<f64>().ok() == Some(derived)).then_some(key)
            });
            match follows {
                Some(key) => out.push_str(&format!("# {line}  (follows mpc.dt_s; uncomment to fix {key})")),
                None => out.push_str(line),
            }
            out.push('\n');
        }
        out
    }

    /// Checks every value against its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let p = &self.plant;
        positive("plant.cart_mass_kg", p.cart_mass_kg)?;
        positive("plant.pole_mass_kg", p.pole_mass_kg)?;
        positive("plant.half_length_m", p.half_length_m)?;
        non_negative("plant.gravity_mps2", p.gravity_mps2)?;
        // Beyond mu = 1 the mass matrix of Eq. (10) can become singular near theta = ±π/2.
        within("plant.mu", p.mu, 0.0, 1.0)?;
        non_negative("plant.cart_viscous_ns_per_m", p.cart_viscous_ns_per_m)?;
        non_negative("plant.hinge_damping_nms_per_rad", p.hinge_damping_nms_per_rad)?;
        non_negative("plant.v0_mps", p.v0_mps)?;
        check(
            "plant.vc_mps",
            p.vc_mps,
            p.vc_mps.is_finite() && p.vc_mps > p.v0_mps,
            &format!("vc_mps > plant.v0_mps = {}", p.v0_mps),
        )?;
        for (i, name) in ["y_m", "y_dot_mps", "theta_rad", "theta_dot_radps"].iter().enumerate() {
            check(&format!("plant.x0[{i}] ({name})"), p.x0[i], p.x0[i].is_finite(), "a finite number")?;
        }
        check(
            "plant.rail_half_length_m",
            p.rail_half_length_m,
            p.rail_half_length_m >= 0.0 && p.rail_half_length_m <= 1e6,
            "0 (no rail) or 0 < rail_half_length_m <= 1e6",
        )?;
        if p.rail_half_length_m > 0.0 {
            check(
                "plant.x0[0] (y_m)",
                p.x0[0],
                p.x0[0].abs() <= p.rail_half_length_m,
                &format!("on the rail, |y| <= plant.rail_half_length_m = {}", p.rail_half_length_m),
            )?;
        }
        check(
            "plant.integrator_rtol",
            p.integrator_rtol,
            p.integrator_rtol >= 1e-14 && p.integrator_rtol <= 1e-2,
            "1e-14 <= rtol <= 1e-2",
        )?;
        check(
            "plant.integrator_atol",
            p.integrator_atol,
            p.integrator_atol >= 1e-16 && p.integrator_atol <= 1e-2,
            "1e-16 <= atol <= 1e-2",
        )?;

        let m = &self.mpc;
        check_count("mpc.np", m.np, m.np >= 1 && m.np <= 5000, "1 <= np <= 5000")?;
        check_count("mpc.nc", m.nc, m.nc >= 1 && m.nc <= m.np, &format!("1 <= nc <= mpc.np = {}", m.np))?;
        check("mpc.dt_s", m.dt_s, m.dt_s >= 1e-5 && m.dt_s <= 1.0, "1e-5 <= dt_s <= 1")?;
        positive("mpc.u_max_n", m.u_max_n)?;
        positive("mpc.du_max_n", m.du_max_n)?;
        positive("mpc.y_max_m", m.y_max_m)?;
        check(
            "mpc.theta_max_rad",
            m.theta_max_rad,
            m.theta_max_rad > 0.0 && m.theta_max_rad <= std::f64::consts::PI,
            "0 < theta_max_rad <= π",
        )?;
        non_negative("mpc.w_y", m.w_y)?;
        non_negative("mpc.w_theta", m.w_theta)?;
        // w_du > 0 keeps the QP's Hessian positive definite whatever G is.
        positive("mpc.w_du", m.w_du)?;
        positive("mpc.slack_weight", m.slack_weight)?;

        let k = &self.controller;
        for (i, name) in ["y", "y_dot", "theta", "theta_dot"].iter().enumerate() {
            check(
                &format!("controller.lqr_q[{i}] ({name})"),
                k.lqr_q[i],
                k.lqr_q[i] >= 0.0 && k.lqr_q[i] <= 1e12,
                "0 <= weight <= 1e12",
            )?;
        }
        check("controller.lqr_r", k.lqr_r, k.lqr_r >= 1e-12 && k.lqr_r <= 1e12, "1e-12 <= lqr_r <= 1e12")?;

        let r = &self.run;
        check(
            "run.connect_timeout_s",
            r.connect_timeout_s,
            r.connect_timeout_s >= 0.1 && r.connect_timeout_s <= 3600.0,
            "0.1 <= connect_timeout_s <= 3600",
        )?;
        check(
            "run.lockstep_timeout_s",
            r.lockstep_timeout_s,
            r.lockstep_timeout_s >= 0.1 && r.lockstep_timeout_s <= 3600.0,
            "0.1 <= lockstep_timeout_s <= 3600",
        )?;
        check(
            "run.hlog_interval_s",
            r.hlog_interval_s,
            r.hlog_interval_s >= 0.001 && r.hlog_interval_s <= 3600.0,
            "0.001 <= hlog_interval_s <= 3600",
        )?;
        check("run.duration_s", r.duration_s, r.duration_s > 0.0 && r.duration_s <= 1e6, "0 < duration_s <= 1e6")?;
        check(
            "run.fall_angle_rad",
            r.fall_angle_rad,
            r.fall_angle_rad > 0.0 && r.fall_angle_rad <= std::f64::consts::PI,
            "0 < fall_angle_rad <= π",
        )?;
        let period_us = m.dt_s * 1e6;
        check(
            "run.deadline_us",
            r.deadline_us,
            r.deadline_us > 0.0 && r.deadline_us <= period_us,
            &format!("0 < deadline_us <= the control period, mpc.dt_s = {period_us} µs"),
        )?;
        check(
            "run.force_timeout_s",
            r.force_timeout_s,
            r.force_timeout_s >= m.dt_s && r.force_timeout_s <= 60.0,
            &format!("mpc.dt_s = {} <= force_timeout_s <= 60", m.dt_s),
        )?;
        check(
            "run.predictive_margin_us",
            r.predictive_margin_us,
            r.predictive_margin_us >= 0.0 && r.predictive_margin_us < period_us,
            &format!("0 <= predictive_margin_us < the control period, {period_us} µs"),
        )?;
        check(
            "run.predictive_spin_us",
            r.predictive_spin_us,
            r.predictive_spin_us >= 0.0 && r.predictive_spin_us < period_us,
            &format!("0 <= predictive_spin_us < the control period, {period_us} µs"),
        )?;
        let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        for (key, cpu) in [("run.plant_cpu", r.plant_cpu), ("run.controller_cpu", r.controller_cpu)] {
            check_count(key, cpu, cpu < cpus || !r.pin_cpus, &format!("0 <= cpu < {cpus} (this host's CPUs)"))?;
        }
        check_count("run.fifo_priority", r.fifo_priority, r.fifo_priority <= 99, "0 (off) or 1..=99")?;
        check_count("run.timer_slack_ns", r.timer_slack_ns, r.timer_slack_ns <= 1_000_000_000, "0..=1e9")?;

        let remote = &self.remote;
        if !remote.listen.is_empty()
            && let Some(allowed) = RemoteConfig::endpoint_problem(&remote.listen)
        {
            return Err(ConfigError::OutOfRange {
                key: "remote.listen".into(),
                value: format!("{:?}", remote.listen),
                allowed,
            });
        }
        // The certificate and key go with a tls/ endpoint, both or neither: a link that looks
        // encrypted in its file and is not would be worse than none.
        let tls_listen = remote.listen.starts_with("tls/");
        for (key, path) in
            [("remote.tls_certificate", &remote.tls_certificate), ("remote.tls_private_key", &remote.tls_private_key)]
        {
            if path.contains('\0') {
                return Err(ConfigError::OutOfRange {
                    key: key.into(),
                    value: format!("{path:?}"),
                    allowed: "a PEM file's path (no NUL character)".into(),
                });
            }
            if tls_listen && path.is_empty() {
                return Err(ConfigError::OutOfRange {
                    key: key.into(),
                    value: "\"\"".into(),
                    allowed: format!("a PEM file's path: remote.listen {:?} is a TLS endpoint", remote.listen),
                });
            }
            if !remote.listen.is_empty() && !tls_listen && !path.is_empty() {
                return Err(ConfigError::OutOfRange {
                    key: key.into(),
                    value: format!("{path:?}"),
                    allowed: format!("\"\" with remote.listen {:?} (only a tls/ endpoint is encrypted)", remote.listen),
                });
            }
        }
        if let Some(allowed) = RemoteConfig::token_problem(&remote.token) {
            return Err(ConfigError::OutOfRange {
                key: "remote.token".into(),
                value: format!("{:?}", remote.token),
                allowed: allowed.into(),
            });
        }
        check_count(
            "remote.link_cpu",
            remote.link_cpu,
            remote.link_cpu < cpus || !r.pin_cpus,
            &format!("0 <= cpu < {cpus} (this host's CPUs)"),
        )?;

        let c = &self.can;
        if c.interface.is_empty() || c.interface.len() >= 16 || c.interface.contains(['/', ' ', '\0']) {
            return Err(ConfigError::OutOfRange {
                key: "can.interface".into(),
                value: format!("{:?}", c.interface),
                allowed: "a network interface name of 1 to 15 characters, e.g. \"vcan0\"".into(),
            });
        }
        check_count("can.cart_node_id", c.cart_node_id, c.cart_node_id <= 63, "0..=63 (6-bit CAN Simple node id)")?;
        check_count(
            "can.pendulum_node_id",
            c.pendulum_node_id,
            c.pendulum_node_id <= 63 && c.pendulum_node_id != c.cart_node_id,
            &format!("0..=63, not can.cart_node_id = {}", c.cart_node_id),
        )?;
        let per_sample = c.encoder_rate_hz * m.dt_s;
        check(
            "can.encoder_rate_hz",
            c.encoder_rate_hz,
            c.encoder_rate_hz == 0.0
                || (per_sample >= 1.0 - 1e-9
                    && (per_sample - per_sample.round()).abs() < 1e-6
                    && c.encoder_rate_hz <= 10_000.0),
            &format!("0 (the control rate) or a whole multiple of 1/mpc.dt_s = {} Hz, at most 10000 Hz", 1.0 / m.dt_s),
        )?;
        positive("can.pulley_radius_m", c.pulley_radius_m)?;
        check("can.cart_zero_rev", c.cart_zero_rev, c.cart_zero_rev.abs() <= 1e6, "|cart_zero_rev| <= 1e6")?;
        check(
            "can.pendulum_zero_rev",
            c.pendulum_zero_rev,
            c.pendulum_zero_rev.abs() <= 1e6,
            "|pendulum_zero_rev| <= 1e6",
        )?;
        check_count("can.pendulum_cpr", c.pendulum_cpr, c.pendulum_cpr <= 1 << 24, "0 (unquantized) or 1..=16777216")?;
        for (key, value) in
            [("can.force_timeout_s", c.force_timeout_s), ("can.watchdog_timeout_s", c.watchdog_timeout_s)]
        {
            // A timeout shorter than a period would fire between every two answers.
            check(key, value, value > m.dt_s && value <= 60.0, &format!("mpc.dt_s = {} s < value <= 60 s", m.dt_s))?;
        }
        within("can.heartbeat_period_s", c.heartbeat_period_s, 1e-3, 10.0)?;
        let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        check_count(
            "can.bridge_cpu",
            c.bridge_cpu,
            c.bridge_cpu < cpus || !r.pin_cpus,
            &format!("0 <= cpu < {cpus} (this host's CPUs)"),
        )?;
        Ok(())
    }

    /// Number of control samples in `duration_s`: rows of the trajectory CSV.
    pub fn samples(&self) -> usize {
        (self.run.duration_s / self.mpc.dt_s).round() as usize
    }
}

/// The largest configuration file read, bytes: a configuration is a few KiB, and a path to
/// `/dev/zero` or a log file must be refused, not read until the kernel kills the reader.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// A text file of at most `limit` bytes; the error says why not.
pub fn read_limited(path: &Path, limit: u64) -> Result<String, String> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut bytes = Vec::new();
    file.take(limit + 1).read_to_end(&mut bytes).map_err(|e| e.to_string())?;
    if bytes.len() as u64 > limit {
        return Err(format!("larger than {} KiB: not a configuration", limit / 1024));
    }
    String::from_utf8(bytes).map_err(|_| "not UTF-8 text".to_string())
}

fn check(key: &str, value: f64, ok: bool, allowed: &str) -> Result<(), ConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange { key: key.into(), value: shown(value), allowed: allowed.into() })
    }
}

/// A number as a message shows it: shortest round-trip digits, with an exponent beyond 1e16 or
/// below 1e-5 (1e308 was echoed as its 309 digits).
pub fn shown(value: f64) -> String {
    let magnitude = value.abs();
    if value.is_finite() && value != 0.0 && !(1e-5..1e16).contains(&magnitude) {
        format!("{value:e}")
    } else {
        value.to_string()
    }
}

fn check_count(key: &str, value: usize, ok: bool, allowed: &str) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange { key: key.into(), value: value.to_string(), allowed: allowed.into() })
    }
}

fn positive(key: &str, value: f64) -> Result<(), ConfigError> {
    check(key, value, value > 0.0, "a finite number > 0")
}

fn non_negative(key: &str, value: f64) -> Result<(), ConfigError> {
    check(key, value, value >= 0.0, "a finite number >= 0")
}

fn within(key: &str, value: f64, low: f64, high: f64) -> Result<(), ConfigError> {
    check(key, value, value >= low && value <= high, &format!("{low} <= value <= {high}"))
}

/// The default as a TOML table, with user layers merged into it key by key.
struct Layered {
    table: toml::Table,
    /// The keys a layer above the default set (`table.key`): these keep their value, the
    /// others of [`DERIVED`] follow what they depend on.
    explicit: SetKeys,
}

/// Keys a configuration file or a `--set` gave, as `table.key`.
pub type SetKeys = std::collections::BTreeSet<String>;

/// Keys whose default depends on the control period: unless a layer sets them, they take
/// `value(dt_s)`, so that changing `mpc.dt_s` alone never leaves another key out of its range.
/// Each rule gives the embedded default's value at its dt_s = 0.05 s.
const DERIVED: &[(&str, &str, DerivedValue)] = &[
    // Half the control period: 25 ms at 20 Hz, 500 µs at 1 kHz (the preset's).
    ("run", "deadline_us", |dt_s| 0.5 * dt_s * 1e6),
    // 0.2 s, or four periods when that is longer.
    ("run", "force_timeout_s", |dt_s| (4.0 * dt_s).max(0.2)),
    ("can", "force_timeout_s", |dt_s| (4.0 * dt_s).max(0.2)),
    ("can", "watchdog_timeout_s", |dt_s| (4.0 * dt_s).max(0.2)),
    // 50 µs and 200 µs, or a quarter and a half of a period shorter than those allow.
    ("run", "predictive_margin_us", |dt_s| (0.25 * dt_s * 1e6).min(50.0)),
    ("run", "predictive_spin_us", |dt_s| (0.5 * dt_s * 1e6).min(200.0)),
];

/// A derived key's value at the control period dt_s (s).
type DerivedValue = fn(f64) -> f64;

/// The value `table.key` takes at `dt_s` when nobody sets it, if it is a [`DERIVED`] key.
fn derived_default(table: &str, key: &str, dt_s: f64) -> Option<f64> {
    DERIVED.iter().find(|(t, k, _)| *t == table && *k == key).map(|(_, _, value)| value(dt_s))
}

impl Layered {
    fn default_layer() -> Layered {
        Layered {
            table: DEFAULT_TOML.parse().expect("the embedded default is valid TOML"),
            explicit: Default::default(),
        }
    }

    fn overlay_text(&mut self, text: &str, origin: &str) -> Result<(), ConfigError> {
        let user: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| ConfigError::Syntax { origin: origin.into(), message: e.to_string() })?;
        for (table_name, value) in user {
            let Some(toml::Value::Table(_)) = self.table.get(&table_name) else {
                return Err(ConfigError::UnknownKey {
                    origin: origin.into(),
                    key: table_name,
                    known: self.table.keys().map(|k| format!("[{k}]")).collect::<Vec<_>>().join(", "),
                });
            };
            let toml::Value::Table(user_keys) = value else {
                return Err(ConfigError::WrongType {
                    origin: origin.into(),
                    key: table_name.clone(),
                    value: value.to_string(),
                    expected: format!("a table [{table_name}]"),
                });
            };
            for (key, value) in user_keys {
                self.set(&table_name, &key, value, origin)?;
            }
        }
        Ok(())
    }

    fn overlay_set(&mut self, arg: &str) -> Result<(), ConfigError> {
        let bad = || ConfigError::BadSet { arg: arg.into() };
        let (path, raw) = arg.split_once('=').ok_or_else(bad)?;
        let (table, key) = path.trim().split_once('.').ok_or_else(bad)?;
        // A value that is not TOML (`plant.model=paper`) is taken as a bare string.
        let value = format!("v = {raw}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(raw.trim().to_string()));
        self.set(table, key, value, &format!("--set {arg}"))
    }

    fn set(&mut self, table: &str, key: &str, value: toml::Value, origin: &str) -> Result<(), ConfigError> {
        let full_key = format!("{table}.{key}");
        let keys = match self.table.get_mut(table) {
            Some(toml::Value::Table(keys)) => keys,
            _ => {
                return Err(ConfigError::UnknownKey {
                    origin: origin.into(),
                    key: full_key,
                    known: self.table.keys().map(|k| format!("[{k}]")).collect::<Vec<_>>().join(", "),
                });
            }
        };
        let Some(default) = keys.get(key) else {
            return Err(ConfigError::UnknownKey {
                origin: origin.into(),
                key: full_key,
                known: keys.keys().map(|k| format!("{table}.{k}")).collect::<Vec<_>>().join(", "),
            });
        };
        let shown = value.to_string();
        let value = conform(default, value).map_err(|expected| ConfigError::WrongType {
            origin: origin.into(),
            key: full_key.clone(),
            value: shown,
            expected,
        })?;
        if let Some((_, _, allowed)) = ENUM_KEYS.iter().find(|(t, k, _)| *t == table && *k == key) {
            let text = value.as_str().unwrap_or_default();
            if !allowed.contains(&text) {
                return Err(ConfigError::OutOfRange {
                    key: full_key,
                    value: format!("{text:?}"),
                    allowed: allowed.iter().map(|a| format!("{a:?}")).collect::<Vec<_>>().join(" | "),
                });
            }
        }
        keys.insert(key.to_string(), value);
        self.explicit.insert(full_key);
        Ok(())
    }

    fn finish(mut self) -> Result<Config, ConfigError> {
        let dt_s = self.table.get("mpc").and_then(|m| m.get("dt_s")).and_then(toml::Value::as_float);
        if let Some(dt_s) = dt_s {
            for (table, key, value) in DERIVED {
                if !self.explicit.contains(&format!("{table}.{key}"))
                    && let Some(toml::Value::Table(keys)) = self.table.get_mut(*table)
                {
                    keys.insert(key.to_string(), toml::Value::Float(value(dt_s)));
                }
            }
        }
        // On a one-CPU host the controller's default CPU is the plant's.
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        if !self.explicit.contains("run.controller_cpu")
            && let Some(toml::Value::Table(run)) = self.table.get_mut("run")
        {
            run.insert("controller_cpu".into(), toml::Value::Integer(1.min(cpus as i64 - 1)));
        }
        // The bench's link takes the CPU its controller would have had (none runs here then).
        let controller_cpu = self.table.get("run").and_then(|r| r.get("controller_cpu")).cloned();
        if !self.explicit.contains("remote.link_cpu")
            && let (Some(cpu), Some(toml::Value::Table(remote))) = (controller_cpu, self.table.get_mut("remote"))
        {
            remote.insert("link_cpu".into(), cpu);
        }
        let config: Config = toml::Value::Table(self.table).try_into().map_err(|e: toml::de::Error| {
            ConfigError::Syntax { origin: "configuration".into(), message: e.to_string() }
        })?;
        config.validate()?;
        Ok(config)
    }
}

/// Makes `value` take the TOML type of `default` (an integer is accepted for a float), or says
/// what was expected.
fn conform(default: &toml::Value, value: toml::Value) -> Result<toml::Value, String> {
    use toml::Value as V;
    match (default, value) {
        (V::String(_), v @ V::String(_)) => Ok(v),
        (V::Float(_), v @ V::Float(_)) => Ok(v),
        (V::Float(_), V::Integer(i)) => Ok(V::Float(i as f64)),
        (V::Integer(_), V::Integer(i)) if i >= 0 => Ok(V::Integer(i)),
        (V::Integer(_), V::Integer(_)) => Err("a non-negative integer".into()),
        (V::Boolean(_), v @ V::Boolean(_)) => Ok(v),
        (V::Array(d), V::Array(items)) => {
            if items.len() != d.len() {
                return Err(format!("an array of {} numbers", d.len()));
            }
            items
                .into_iter()
                .zip(d)
                .map(|(item, d)| conform(d, item))
                .collect::<Result<Vec<_>, _>>()
                .map(V::Array)
                .map_err(|_| format!("an array of {} numbers", d.len()))
        }
        (d, v) => Err(format!("{} (got {} {v})", kind(d), kind_article(&v))),
    }
}

fn kind(value: &toml::Value) -> &'static str {
    match value {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "a non-negative integer",
        toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "true or false",
        toml::Value::Array(_) => "an array",
        _ => "a table",
    }
}

fn kind_article(value: &toml::Value) -> &'static str {
    match value {
        toml::Value::String(_) => "the string",
        toml::Value::Integer(_) => "the integer",
        toml::Value::Float(_) => "the float",
        toml::Value::Boolean(_) => "the boolean",
        toml::Value::Array(_) => "the array",
        _ => "the table",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(sets: &[&str]) -> Result<Config, ConfigError> {
        Config::load(None, &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>())
    }

    #[test]
    fn keys_tied_to_the_period_follow_it_unless_set() {
        let default = Config::default();
        assert_eq!(
            (default.run.deadline_us, default.run.force_timeout_s, default.can.watchdog_timeout_s),
            (25_000.0, 0.2, 0.2)
        );
        // 100 Hz: half a period of deadline; the 0.2 s timeouts still fit.
        let fast = load(&["mpc.dt_s=0.01"]).unwrap();
        assert_eq!((fast.run.deadline_us, fast.run.force_timeout_s), (5_000.0, 0.2));
        // 2 Hz: the timeouts grow to four periods, so they outlast a period.
        let slow = load(&["mpc.dt_s=0.5"]).unwrap();
        assert_eq!(slow.run.deadline_us, 250_000.0);
        assert_eq!((slow.run.force_timeout_s, slow.can.force_timeout_s, slow.can.watchdog_timeout_s), (2.0, 2.0, 2.0));
        // 10 kHz: the predictive wait's margins shrink below the 100 µs period.
        let tiny = load(&["mpc.dt_s=0.0001"]).unwrap();
        assert_eq!((tiny.run.predictive_margin_us, tiny.run.predictive_spin_us), (25.0, 50.0));
        // A value the user gives is kept, and refused when it contradicts the period.
        assert_eq!(load(&["mpc.dt_s=0.01", "run.deadline_us=1000"]).unwrap().run.deadline_us, 1000.0);
        let refused = load(&["run.deadline_us=25000", "mpc.dt_s=0.01"]).unwrap_err().to_string();
        assert!(refused.contains("run.deadline_us") && refused.contains("25000"), "{refused}");
    }

    /// The bench's link takes the controller's CPU (the plant's is held by a plant polling for its
    /// force), wherever the controller's is put, unless the link's own is set.
    #[test]
    fn the_links_cpu_follows_the_controllers_unless_set() {
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let default = Config::default();
        assert_eq!(default.remote.link_cpu, default.run.controller_cpu);
        assert_eq!(default.run.controller_cpu, 1.min(cpus - 1));
        let moved = load(&["run.controller_cpu=0", "run.plant_cpu=0"]).unwrap();
        assert_eq!(moved.remote.link_cpu, 0);
        if cpus > 1 {
            let set = load(&["remote.link_cpu=0"]).unwrap();
            assert_eq!((set.remote.link_cpu, set.run.controller_cpu), (0, 1));
        }
    }

    /// A tls/ endpoint takes a certificate and its key, both; tcp/ and udp/ take neither (a file
    /// that names a certificate for an unencrypted link would mislead its reader).
    #[test]
    fn tls_files_go_with_a_tls_endpoint_and_only_with_one() {
        let key_of = |sets: &[&str]| match load(sets) {
            Err(ConfigError::OutOfRange { key, .. }) => key,
            other => panic!("{sets:?}: {other:?}"),
        };
        let both = ["remote.tls_certificate=\"bench.pem\"", "remote.tls_private_key=\"bench-key.pem\""];
        let tls = load(&[&["remote.listen=\"tls/10.0.0.1:7447\""][..], &both].concat()).unwrap();
        assert_eq!(tls.remote.tls_certificate, "bench.pem");
        assert_eq!(key_of(&["remote.listen=\"tls/10.0.0.1:7447\""]), "remote.tls_certificate");
        assert_eq!(key_of(&["remote.listen=\"tls/10.0.0.1:7447\"", both[0]]), "remote.tls_private_key");
        assert_eq!(key_of(&[&["remote.listen=\"tcp/10.0.0.1:7447\""][..], &both].concat()), "remote.tls_certificate");
        assert_eq!(key_of(&["remote.listen=\"udp/10.0.0.1:7447\"", both[1]]), "remote.tls_private_key");
        assert!(load(&["remote.listen=\"tcp/10.0.0.1:7447\""]).is_ok());
        assert_eq!(RemoteConfig::endpoint_problem("tls/bench.lab:7447"), None);
        assert!(RemoteConfig::endpoint_problem("quic/bench.lab:7447").unwrap().contains("tls/HOST:PORT"));
    }

    #[test]
    fn with_sets_keeps_derived_keys_following_and_set_keys_fixed() {
        let derived = Config::default().with_sets(&["mpc.dt_s=0.01".into()]).unwrap();
        assert_eq!(derived.run.deadline_us, 5_000.0);
        let fixed = load(&["run.deadline_us=20000"]).unwrap().with_sets(&["mpc.dt_s=0.04".into()]).unwrap();
        assert_eq!(fixed.run.deadline_us, 20_000.0);
        // The effective configuration written out reads back equal.
        assert_eq!(Config::from_toml_str(&derived.to_toml_string()).unwrap(), derived);
    }

    /// `hil-bench config > full.toml` run with another period: the derived keys were written as
    /// comments, so they follow the new period; one set by the user stays a key and stays fixed.
    #[test]
    fn a_saved_configuration_follows_another_period_and_keeps_what_was_set() {
        let saved = Config::default().to_editable_toml_string(&SetKeys::new());
        assert!(saved.contains("# deadline_us = 25000.0  (follows mpc.dt_s"), "{saved}");
        assert_eq!(Config::from_toml_str(&saved).unwrap(), Config::default(), "it reads back equal");
        let dir = std::env::temp_dir().join(format!("hil-editable-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("full.toml");
        std::fs::write(&file, &saved).unwrap();
        let faster = Config::load(Some(&file), &["mpc.dt_s=0.001".into()]).unwrap();
        assert_eq!((faster.run.deadline_us, faster.run.predictive_spin_us), (500.0, 200.0));
        let (config, set_keys) = Config::load_noting_keys(None, &["run.deadline_us=20000".into()]).unwrap();
        let fixed = config.to_editable_toml_string(&set_keys);
        std::fs::write(&file, &fixed).unwrap();
        assert!(fixed.lines().any(|l| l == "deadline_us = 20000.0"), "a value the user set stays a key");
        assert_eq!(Config::load(Some(&file), &["mpc.dt_s=0.04".into()]).unwrap().run.deadline_us, 20_000.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A huge or tiny value out of range is echoed with an exponent, not as its 309 digits.
    #[test]
    fn an_out_of_range_value_is_echoed_short() {
        let error = load(&["plant.mu=1e308"]).unwrap_err().to_string();
        assert!(error.contains("`plant.mu` = 1e308 is out of range"), "{error}");
        assert_eq!((shown(0.05), shown(-2.5e-7), shown(123456.0)), ("0.05".into(), "-2.5e-7".into(), "123456".into()));
    }

    /// A key the user gave stays a key even when it equals the value it would follow to: saved
    /// and run with another period, it keeps the value given (it used to become a comment, and
    /// `--set run.deadline_us=25000` then ran at 50 000 µs with `mpc.dt_s=0.1`).
    #[test]
    fn a_key_set_to_its_derived_value_is_saved_as_a_key() {
        let dir = std::env::temp_dir().join(format!("hil-editable-set-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("full.toml");
        let (config, set_keys) = Config::load_noting_keys(None, &["run.deadline_us=25000".into()]).unwrap();
        assert_eq!(config.run.deadline_us, 0.5 * config.mpc.dt_s * 1e6, "the derived value itself");
        let saved = config.to_editable_toml_string(&set_keys);
        assert!(saved.lines().any(|l| l == "deadline_us = 25000.0"), "{saved}");
        assert!(saved.contains("# force_timeout_s = 0.2  (follows mpc.dt_s"), "an untouched key follows: {saved}");
        std::fs::write(&file, &saved).unwrap();
        let slower = Config::load(Some(&file), &["mpc.dt_s=0.1".into()]).unwrap();
        assert_eq!((slower.run.deadline_us, slower.run.force_timeout_s), (25_000.0, 0.4));
        // A file's keys are given keys too (the 1 kHz preset's explicit deadline_us = 500.0).
        std::fs::write(&file, "[mpc]\ndt_s = 0.001\n[run]\ndeadline_us = 500.0\n").unwrap();
        let (preset, set_keys) = Config::load_noting_keys(Some(&file), &[]).unwrap();
        let saved = preset.to_editable_toml_string(&set_keys);
        assert!(saved.lines().any(|l| l == "deadline_us = 500.0"), "{saved}");
        assert!(saved.contains("# predictive_spin_us = 200.0  (follows"), "{saved}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Overrides change what they name and nothing else: keys of every type (integers, booleans,
    /// arrays, strings, floats) away from their defaults survive (a soak of the 1 kHz preset
    /// once ran np = 15, x0 = 0.8 and no SCHED_FIFO because integers, booleans and arrays were
    /// dropped here).
    #[test]
    fn with_sets_keeps_every_key_it_is_not_told_to_change() {
        let sets = [
            "mpc.np=500",
            "mpc.nc=10",
            "plant.x0=[0.0, 0.0, 0.2, 0.0]",
            "plant.model=paper",
            "run.fifo_priority=50",
            "run.keep_cpu_awake=true",
            "run.wait=spin",
            "mpc.w_du=1e-5",
            "mpc.dt_s=0.001",
        ];
        let base = load(&sets).unwrap();
        assert_eq!(base.with_sets(&[]).unwrap(), base);
        let changed = base.with_sets(&["run.duration_s=7".into()]).unwrap();
        assert_eq!(Config { run: RunConfig { duration_s: 10.0, ..changed.run.clone() }, ..changed }, base);
    }
}
