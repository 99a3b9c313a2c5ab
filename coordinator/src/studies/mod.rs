//! Layer 7: studies over datasets and policies: Table I, the sampling-strategy study, the
//! Diffusion Policy's learning curves and the perturbation heat map.

pub mod dp_curve;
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
    crate::ensure_usage!(
        !opts.reuse_models || opts.study == Study::Table1,
        "--reuse-models: only Table I reuses its models (the other studies train every run)"
    );
    match opts.study {
        Study::Table1 => table1::table1_cmd(opts, rep),
        Study::Sampling => sampling::sampling_cmd(opts, rep),
        Study::DpCurve => dp_curve::dp_curve_cmd(opts, rep),
    }
}
