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
    // The counts a study is asked for, checked here once for all three (their defaults are
    // positive, so only a given 0 fails).
    let zero = |v: Option<usize>| v == Some(0);
    crate::ensure_usage!(
        ![opts.steps, opts.dp_steps, opts.epochs, opts.dp_epochs]
            .into_iter()
            .any(zero),
        "--steps, --dp-steps, --epochs and --dp-epochs must be at least 1"
    );
    crate::ensure_usage!(opts.seeds != Some(0), "--seeds must be at least 1");
    crate::ensure_usage!(
        ![opts.episodes, opts.min_perturbed, opts.max_episodes].contains(&Some(0)),
        "--episodes, --min-perturbed and --max-episodes must be at least 1"
    );
    crate::ensure_usage!(
        !opts.policies.is_empty(),
        "--policies needs at least one class"
    );
    crate::ensure_usage!(
        opts.study != Study::DpCurve || opts.dp_steps.is_none_or(|n| n >= 8),
        "--dp-steps must be at least 8 (the learning curve's points)"
    );
    match opts.study {
        Study::Table1 => table1::run(opts, rep),
        Study::Sampling => sampling::run(opts, rep),
        Study::DpCurve => dp_curve::run(opts, rep),
    }
}
