//! What every pendulum-hil process must agree on: the configuration schema and its validation,
//! the messages and services of a run, and the clocks and real-time knobs.

pub mod config;
pub mod fault;
pub mod inbox;
pub mod ipc;
pub mod messages;
pub mod rt;
pub mod safety;

pub use config::{
    Config, ConfigError, ControllerConfig, ControllerKind, MpcConfig, OutputConstraints, PlantConfig, PlantModel,
    QpSolver, RemoteConfig, RunConfig, WaitStrategy,
};
