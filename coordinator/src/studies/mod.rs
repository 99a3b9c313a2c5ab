//! Layer 7: studies over datasets and policies: Table I, the sampling-strategy study, the
//! Diffusion Policy's learning curves; `vfaug reproduce` (`commands::reproduce`) runs them.

pub mod dp_curve;
pub mod options;
pub mod sampling;
pub mod table1;

pub use options::{ReproduceOptions, Study};
