//! Types shared by every vfaug crate: the observation/action layout, the configuration, and the
//! deterministic random streams. This crate is a leaf: it depends on nothing of ours.

pub mod config;
pub mod config_reference;
pub mod episodes;
pub mod fuzz;
pub mod layout;
pub mod rng;
pub mod wire;

pub use config::{
    BoxObstacle, CameraConfig, Config, ConfigError, DatasetConfig, FieldConfig, OnPolicyConfig,
    PlannerConfig, Strategy, TaskConfig,
};
pub use layout::{ACTION_DIM, Action, LAYOUT_VERSION, OBS_DIM, Observation};
pub use rng::{Domain, Rng};
