//! `vfaug train`: a policy trained on a dataset, by optimizer steps (the default) or epochs.

use crate::train::{Budget, DpChoice, PolicyClass, TrainRequest, train_file};
use crate::util::output;

/// Options of `vfaug train`.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Dataset file (MCAP from generate/augment, or a demo file).
    pub dataset: std::path::PathBuf,
    /// Policy class: `mlp` or `dp` (Diffusion Policy).
    pub policy: crate::train::PolicyClass,
    /// Output directory (model.safetensors + policy.json).
    pub out: std::path::PathBuf,
    /// Passes over the data, instead of a step budget.
    pub epochs: Option<usize>,
    /// Optimizer steps in all (default: [`PolicyClass::default_steps`], Table I's).
    pub steps: Option<usize>,
    /// Seed of initialisation and shuffling.
    pub seed: u64,
    /// Observations the policy conditions on (default: 1 for the MLP, 2 for the Diffusion Policy).
    pub obs_horizon: Option<usize>,
    /// Diffusion Policy: network and training choices.
    pub dp: DpChoice,
    /// Diffusion Policy: optimizer steps after which the EMA weights are saved as well.
    pub snapshot_at: Vec<usize>,
    /// Peak learning rate (default per class when `None`).
    pub lr: Option<f64>,
    /// Replace an existing checkpoint.
    pub force: bool,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// The `vfaug train` command.
pub fn run(args: &TrainOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    crate::ensure_usage!(args.epochs != Some(0), "--epochs must be at least 1");
    crate::ensure_usage!(args.steps != Some(0), "--steps must be at least 1");
    // Epochs only when asked for; otherwise Table I's step budget.
    let budget = Budget::of(args.epochs, args.steps, args.policy.default_steps());
    crate::ensure!(
        args.obs_horizon.is_none_or(|h| (1..=16).contains(&h)),
        "--obs-horizon must be in 1..=16"
    );
    crate::ensure_usage!(
        args.snapshot_at.is_empty() || args.policy == PolicyClass::Dp,
        "--snapshot-at is for the Diffusion Policy (--policy dp)"
    );
    crate::ensure_usage!(
        !args.snapshot_at.contains(&0),
        "--snapshot-at steps must be at least 1"
    );
    crate::ensure_usage!(
        args.lr
            .is_none_or(|lr| lr.is_finite() && lr > 0.0 && lr <= 1.0),
        "--lr must be a learning rate in (0, 1]"
    );
    let new_dirs = output::NewDirs::of(&args.out);
    output::check_writable(&args.out.join("policy.json"), args.force)?;
    let trained = train_file(
        &args.dataset,
        &args.out,
        TrainRequest {
            class: args.policy,
            epochs: budget.epochs(),
            steps: budget.steps(),
            seed: args.seed,
            obs_horizon: args.obs_horizon,
            dp: args.dp,
            snapshots: args.snapshot_at.clone(),
            lr: args.lr,
        },
        None,
        args.run.quiet,
    );
    let j = trained?;
    new_dirs.keep();
    rep.line(format!(
        "trained {} on {} samples for {} steps ({} epochs): loss {:.5} → {:.5}, {:.1} s ({:.2} s an epoch) → {}",
        args.policy.name(),
        j.samples,
        j.steps,
        j.epochs,
        j.first_epoch_loss.unwrap_or(f64::NAN),
        j.final_loss.unwrap_or(f64::NAN),
        j.seconds,
        j.seconds_per_epoch_median,
        args.out.display()
    ));
    rep.json(&j.json());
    Ok(())
}
