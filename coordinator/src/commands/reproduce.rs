//! `vfaug reproduce`: datasets, policies and a study's table (Table I, the sampling study, the
//! Diffusion Policy's learning curves) in one command.

pub use crate::studies::{ReproduceOptions, Study};
use crate::studies::{dp_curve, sampling, table1};

/// `vfaug reproduce`: the study `opts.study` names.
pub fn run(
    opts: &ReproduceOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    crate::ensure_usage!(
        !opts.reuse_models || opts.study == Study::Table1,
        "--reuse-models: only Table I reuses its models (the other studies train every run)"
    );
    match opts.study {
        Study::Table1 => table1::run(opts, rep),
        Study::Sampling => sampling::run(opts, rep),
        Study::DpCurve => dp_curve::run(opts, rep),
    }
}
