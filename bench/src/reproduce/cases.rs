//! The paper's experiments: the curves of each figure group, Table 3's horizons, the shared
//! start, and the configuration and simulation of one case.

use crate::csv::Row;
use crate::metrics::{self, SettleBand};
use crate::sim::{self, SimOutcome};
use anyhow::Result;
use hil_core::{Config, OutputConstraints, PlantModel};

/// One curve of a figure: a label, a colour, and the overrides that make it.
pub struct Case {
    pub slug: &'static str,
    pub label: &'static str,
    pub color: plotters::style::RGBColor,
    pub sets: &'static [&'static str],
}

/// A group of three figures (y, theta, u) over the same cases.
pub struct Group {
    /// Files start with this, e.g. "figs05-07".
    pub slug: &'static str,
    /// "Figs. 5-7".
    pub title: &'static str,
    /// Its figures: file stem, title and the quantity drawn (0 y, 1 theta, 2 u).
    pub figures: &'static [(&'static str, &'static str, usize)],
    pub cases: &'static [Case],
}

const BLACK: plotters::style::RGBColor = plotters::style::RGBColor(0, 0, 0);
const BLUE: plotters::style::RGBColor = plotters::style::RGBColor(30, 90, 220);
const RED: plotters::style::RGBColor = plotters::style::RGBColor(210, 30, 30);
const GREEN: plotters::style::RGBColor = plotters::style::RGBColor(20, 150, 60);

pub const GROUPS: &[Group] = &[
    Group {
        slug: "figs05-07",
        title: "Figs. 5-7",
        figures: &[("fig05", "Fig. 5", 0), ("fig06", "Fig. 6", 1), ("fig07", "Fig. 7", 2)],
        cases: &[
            Case { slug: "black", label: "mu 0.05, u_max 500 N", color: BLACK, sets: &[] },
            Case { slug: "blue", label: "mu 0 (no Coulomb friction)", color: BLUE, sets: &["plant.mu=0"] },
            Case { slug: "red", label: "u_max 50 N", color: RED, sets: &["mpc.u_max_n=50"] },
        ],
    },
    Group {
        slug: "figs08-10",
        title: "Figs. 8-10",
        figures: &[("fig08", "Fig. 8", 0), ("fig09", "Fig. 9", 1), ("fig10", "Fig. 10", 2)],
        cases: &[
            Case { slug: "nc2", label: "Np 15, Nc 2", color: RED, sets: &["mpc.np=15", "mpc.nc=2"] },
            Case { slug: "nc5", label: "Np 15, Nc 5", color: BLUE, sets: &["mpc.np=15", "mpc.nc=5"] },
            Case { slug: "nc8", label: "Np 15, Nc 8", color: BLACK, sets: &["mpc.np=15", "mpc.nc=8"] },
        ],
    },
    Group {
        slug: "figs11-13",
        title: "Figs. 11-13",
        figures: &[("fig11", "Fig. 11", 0), ("fig12", "Fig. 12", 1), ("fig13", "Fig. 13", 2)],
        cases: &[
            Case { slug: "np10", label: "Np 10, Nc 5", color: RED, sets: &["mpc.np=10", "mpc.nc=5"] },
            Case { slug: "np15", label: "Np 15, Nc 5", color: BLUE, sets: &["mpc.np=15", "mpc.nc=5"] },
            Case { slug: "np20", label: "Np 20, Nc 5", color: GREEN, sets: &["mpc.np=20", "mpc.nc=5"] },
        ],
    },
    // Not the paper's: does the fluctuation of Figs. 5-7 depend on the controller?
    Group {
        slug: "controllers",
        title: "The case of Figs. 5-7 under the LQR",
        figures: &[("fig_controllers_theta", "MPC and LQR", 1)],
        cases: &[
            Case { slug: "mpc", label: "MPC, mu 0.05", color: BLACK, sets: &[] },
            Case { slug: "mpc-mu0", label: "MPC, mu 0", color: BLUE, sets: &["plant.mu=0"] },
            Case { slug: "lqr", label: "LQR, mu 0.05", color: RED, sets: &["controller.kind=lqr"] },
            Case { slug: "lqr-mu0", label: "LQR, mu 0", color: GREEN, sets: &["controller.kind=lqr", "plant.mu=0"] },
        ],
    },
];

/// Table 3's combinations (Np, Nc) and the paper's MATLAB time for one 10 s simulation, s.
pub const TABLE3: [(usize, usize, f64); 5] =
    [(15, 2, 1.29), (15, 5, 1.35), (15, 8, 1.52), (10, 5, 1.21), (20, 5, 1.55)];

/// The paper's initial state, duration and controller for every experiment.
pub const PAPER_SETS: &[&str] = &["plant.x0=[0.0, 0.0, 0.8, 0.0]", "run.duration_s=10.0", "controller.kind=mpc"];

/// Settled: the first time after which |y| and |theta| stay in the band, before the run ends.
pub fn settling(rows: &[Row]) -> Option<f64> {
    metrics::settling_time_s(rows, SettleBand::default())
}

pub fn fmt_settling(t: Option<f64>) -> String {
    t.map_or("not settled".into(), |t| format!("{t:.2} s"))
}

pub fn config_for(base: &Config, model: PlantModel, extra: &[&str]) -> Result<Config> {
    let mut sets: Vec<String> = PAPER_SETS.iter().map(|s| s.to_string()).collect();
    sets.push(format!("plant.model={}", model_name(model)));
    sets.extend(extra.iter().map(|s| s.to_string()));
    Ok(base.with_sets(&sets)?)
}

pub fn model_name(model: PlantModel) -> &'static str {
    match model {
        PlantModel::Lagrange => "lagrange",
        PlantModel::Paper => "paper",
    }
}

pub fn policy_name(policy: OutputConstraints) -> &'static str {
    match policy {
        OutputConstraints::Drop => "drop",
        OutputConstraints::Soft => "soft",
        OutputConstraints::Off => "off",
    }
}

pub fn simulate(config: &Config) -> Result<SimOutcome> {
    interrupted_or(sim::simulate(config, config.controller.kind)?)
}

/// The simulation, or the interruption that cut it short (the experiments are then not written).
pub fn interrupted_or(outcome: SimOutcome) -> Result<SimOutcome> {
    if outcome.interrupted {
        return Err(crate::interrupt::Interrupted { phase: "while reproducing the experiments".into() }.into());
    }
    Ok(outcome)
}
