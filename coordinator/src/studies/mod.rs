//! Layer 7: studies over datasets and policies: the sampling-strategy study and the
//! perturbation heat map.

pub mod sampling;
pub mod stress_policy;
