//! What is logged: the plant's state, the forces, friction, the MPC's work, latencies and
//! missed deadlines, and the cart-pole drawn to scale, on the `sim_time` timeline (and
//! `wall_time` for a real-time run).

#[cfg(feature = "viewer")]
use anyhow::Result;
#[cfg(feature = "viewer")]
use rerun::{RecordingStream, TimeColumn};

/// Timeline of the simulated (control-sample) time.
pub const SIM_TIME: &str = "sim_time";
/// Timeline of the host's wall clock (real-time runs).
pub const WALL_TIME: &str = "wall_time";

/// Geometry of the drawing, m.
#[derive(Clone, Copy, Debug)]
pub struct CartPole {
    /// Pendulum length (twice the distance to its centre of mass), m.
    pub pole_length_m: f64,
    /// Half the rail, m (drawn from -rail to +rail).
    pub rail_half_m: f64,
}

#[cfg(feature = "viewer")]
const CART_SIZE_M: [f32; 2] = [0.2, 0.08];

/// A closed-loop trajectory as columns, one entry per control sample.
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// Sample times, s.
    pub t_s: Vec<f64>,
    /// [y m, y_dot m/s, theta rad, theta_dot rad/s] at each sample.
    pub state: Vec<[f64; 4]>,
    /// The controller's force for each sample, N.
    pub u_n: Vec<f64>,
    /// The force the plant applied after each sample, N.
    pub u_applied_n: Vec<f64>,
    /// Friction at each sample [Coulomb, viscous, normal], N.
    pub friction_n: Vec<[f64; 3]>,
    /// The controller's step time, µs.
    pub solve_us: Vec<f64>,
    /// How each force was computed: its path code (0 fast, 1 clarabel, 2 failed, 4 lqr, 5 external).
    pub path: Vec<f64>,
    /// Solver iterations (Clarabel's for the MPC).
    pub iterations: Vec<f64>,
}

#[cfg(feature = "viewer")]
/// Entity paths under `prefix` ("" or e.g. "fig05/black/").
fn at(prefix: &str, path: &str) -> String {
    format!("{prefix}{path}")
}

#[cfg(feature = "viewer")]
/// Logs the static parts: the rail, the cart's size, series styles.
pub(crate) fn log_static(stream: &RecordingStream, prefix: &str, geometry: CartPole) -> Result<()> {
    let rail = geometry.rail_half_m as f32;
    stream.log_static(
        at(prefix, "cartpole/rail"),
        &rerun::LineStrips2D::new([[[-rail, 0.0], [rail, 0.0]]]).with_colors([rerun::Color::from_rgb(120, 120, 120)]),
    )?;
    Ok(())
}

#[cfg(feature = "viewer")]
/// The cart (a box on the rail) and the rod for each state, y up (the 2D view's y points down).
fn drawing(state: &[f64; 4], geometry: CartPole) -> ([f32; 2], [[f32; 2]; 2]) {
    let (y, theta) = (state[0] as f32, state[2] as f32);
    let l = geometry.pole_length_m as f32;
    let pivot = [y, -CART_SIZE_M[1] / 2.0];
    let tip = [y + l * theta.sin(), pivot[1] - l * theta.cos()];
    ([y, -CART_SIZE_M[1] / 2.0], [pivot, tip])
}

#[cfg(feature = "viewer")]
/// Sends a whole trajectory at once, one chunk per entity (`send_columns`).
pub(crate) fn log_trace(stream: &RecordingStream, prefix: &str, trace: &Trace, geometry: CartPole) -> Result<()> {
    log_static(stream, prefix, geometry)?;
    let time = || TimeColumn::new_duration_secs(SIM_TIME, trace.t_s.iter().copied());
    let scalar = |path: &str, values: Vec<f64>| -> Result<()> {
        if !values.is_empty() {
            stream.send_columns(at(prefix, path), [time()], rerun::Scalars::new(values).columns_of_unit_batches()?)?;
        }
        Ok(())
    };
    let component = |i: usize| trace.state.iter().map(|s| s[i]).collect::<Vec<_>>();
    scalar("plant/y", component(0))?;
    scalar("plant/y_dot", component(1))?;
    scalar("plant/theta", component(2))?;
    scalar("plant/theta_dot", component(3))?;
    scalar("control/u", trace.u_n.clone())?;
    scalar("control/u_applied", trace.u_applied_n.clone())?;
    for (i, name) in ["coulomb_n", "viscous_n", "normal_n"].iter().enumerate() {
        scalar(&format!("plant/friction/{name}"), trace.friction_n.iter().map(|f| f[i]).collect())?;
    }
    scalar("mpc/solve_us", trace.solve_us.clone())?;
    scalar("mpc/path", trace.path.clone())?;
    scalar("mpc/iterations", trace.iterations.clone())?;
    let (carts, rods): (Vec<_>, Vec<_>) = trace.state.iter().map(|s| drawing(s, geometry)).unzip();
    stream.send_columns(
        at(prefix, "cartpole/cart"),
        [time()],
        rerun::Boxes2D::from_centers_and_sizes(carts, std::iter::repeat_n(CART_SIZE_M, trace.state.len()))
            .columns_of_unit_batches()?,
    )?;
    stream.send_columns(
        at(prefix, "cartpole/rod"),
        [time()],
        rerun::LineStrips2D::new(rods).columns_of_unit_batches()?,
    )?;
    Ok(())
}

/// Most hops a sample has (the report has eight).
pub const MAX_HOPS: usize = 12;

/// (hop, µs) for the hops measured on one sample, without a heap.
#[derive(Clone, Copy, Debug, Default)]
pub struct Latencies {
    hops: [(&'static str, f64); MAX_HOPS],
    len: usize,
}

impl Latencies {
    /// Adds a hop (beyond MAX_HOPS it is left out).
    pub fn push(&mut self, hop: &'static str, us: f64) {
        if let Some(slot) = self.hops.get_mut(self.len) {
            *slot = (hop, us);
            self.len += 1;
        }
    }

    pub fn iter(&self) -> impl Iterator<Item = &(&'static str, f64)> {
        self.hops[..self.len].iter()
    }
}

/// One sample of a live run.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sample {
    /// Sample time k dt, s.
    pub t_s: f64,
    /// When it was sampled, ns since the Unix epoch.
    pub wall_ns: i64,
    pub state: [f64; 4],
    /// The controller's force (None when it missed), N.
    pub u_n: Option<f64>,
    pub u_applied_n: f64,
    pub friction_n: [f64; 3],
    pub solve_us: Option<f64>,
    pub path: Option<u32>,
    pub iterations: Option<u32>,
    /// Every hop measured on this sample.
    pub latencies_us: Latencies,
    /// The deadline was missed: by how much, µs (None: no answer at all).
    pub missed: Option<Option<f64>>,
    /// What happened to the pendulum at this sample, logged on `events` ("pendulum fell",
    /// "cart at the rail end"), once each.
    pub event: Option<&'static str>,
    /// Sample number.
    pub seq: u64,
}

#[cfg(feature = "viewer")]
/// Logs one live sample on both timelines.
pub(crate) fn log_sample(stream: &RecordingStream, sample: &Sample, geometry: CartPole) -> Result<()> {
    stream.set_duration_secs(SIM_TIME, sample.t_s);
    stream.set_timestamp_nanos_since_epoch(WALL_TIME, sample.wall_ns);
    let scalar = |path: &str, value: f64| stream.log(path, &rerun::Scalars::single(value));
    let [y, y_dot, theta, theta_dot] = sample.state;
    scalar("plant/y", y)?;
    scalar("plant/y_dot", y_dot)?;
    scalar("plant/theta", theta)?;
    scalar("plant/theta_dot", theta_dot)?;
    if let Some(u) = sample.u_n {
        scalar("control/u", u)?;
    }
    scalar("control/u_applied", sample.u_applied_n)?;
    for (i, name) in ["coulomb_n", "viscous_n", "normal_n"].iter().enumerate() {
        scalar(&format!("plant/friction/{name}"), sample.friction_n[i])?;
    }
    if let (Some(solve), Some(path), Some(iterations)) = (sample.solve_us, sample.path, sample.iterations) {
        scalar("mpc/solve_us", solve)?;
        scalar("mpc/path", f64::from(path))?;
        scalar("mpc/iterations", f64::from(iterations))?;
    }
    for (hop, us) in sample.latencies_us.iter() {
        scalar(&format!("latency/{hop}_us"), *us)?;
    }
    if let Some(lateness) = sample.missed {
        let text = match lateness {
            Some(us) => format!("deadline missed: sample {} answered {us:.1} µs late", sample.seq),
            None => format!("deadline missed: sample {} never answered", sample.seq),
        };
        stream.log("events", &rerun::TextLog::new(text).with_level(rerun::TextLogLevel::WARN))?;
    }
    if let Some(event) = sample.event {
        stream.log("events", &rerun::TextLog::new(event).with_level(rerun::TextLogLevel::WARN))?;
    }
    let (cart, rod) = drawing(&sample.state, geometry);
    stream.log("cartpole/cart", &rerun::Boxes2D::from_centers_and_sizes([cart], [CART_SIZE_M]))?;
    stream.log("cartpole/rod", &rerun::LineStrips2D::new([rod]))?;
    Ok(())
}
