//! The work vfaug's workers do: the simulated cube-lifting task, its scripted controller, and
//! (in later modules) the planner, the velocity field and rollouts.

mod band;
pub mod demos;
pub mod eval;
pub mod field;
pub mod ipc;
pub mod job;
pub mod leaks;
pub mod math;
pub mod onpolicy;
pub mod order;
pub mod planner;
pub mod pool_worker;
pub mod procs;
pub mod pulse;
pub mod render;
pub mod rollout;
pub mod scene;
pub mod scripted;
pub mod sim;
pub mod starts;

pub use scripted::{EpisodeStats, ScriptedGrasp, ScriptedParams, run_scripted};
pub use sim::{CubeLiftEnv, InitialState, Snapshot};
