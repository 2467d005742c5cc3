//! What every pendulum-hil process must agree on: the configuration schema, its embedded default
//! and its validation.

pub mod config;

pub use config::{Config, ConfigError, MpcConfig, OutputConstraints, PlantConfig, PlantModel, RunConfig};
