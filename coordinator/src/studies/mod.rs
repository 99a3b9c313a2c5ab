//! Layer 7: studies over datasets and policies: the sampling-strategy study and the
//! perturbation heat map.

pub mod options;
pub mod sampling;
pub mod stress_policy;
pub mod table1;

pub use options::{ReproduceOptions, Study};

/// `vfaug reproduce`: the study `opts.study` names.
pub fn reproduce_cmd(
    opts: &ReproduceOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    match opts.study {
        Study::Table1 => table1::table1_cmd(opts, rep),
        Study::Sampling => sampling::sampling_cmd(opts, rep),
    }
}
