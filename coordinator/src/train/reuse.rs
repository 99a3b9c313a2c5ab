//! `vfaug reproduce --reuse-models`: the checkpoints an earlier run of the study left in its
//! output directory stand in for their trainings when they were trained exactly as this run
//! would train them, so a re-run that changes only the evaluation or the inference settings
//! (a Diffusion Policy's action horizon, its re-plan distance) costs no training.

use crate::Context;
use crate::train::{ModelSpec, PolicyClass, TrainReport, TrainRequest};
use std::path::Path;
use vfaug_policy::Policy;
use vfaug_protocol::layout::LAYOUT_VERSION;

/// The report of the checkpoint in `out` if it holds what `req` would train on the dataset
/// whose SHA-256 is `dataset_sha`; `None` if `out` holds no checkpoint. A checkpoint trained
/// differently is an error naming the difference: it is neither used nor overwritten.
///
/// A Diffusion Policy's inference settings are not part of its training: they are set to the
/// request's in the checkpoint's sidecar (its weights are unchanged).
pub fn reused(
    dataset_sha: &str,
    out: &Path,
    req: &TrainRequest,
) -> crate::Result<Option<TrainReport>> {
    if !out.join("policy.json").exists() {
        return Ok(None);
    }
    let loaded = Policy::load(out, LAYOUT_VERSION)
        .with_context(|| format!("--reuse-models: reading {}", out.display()))?;
    let differs = |what: &str| {
        crate::err!(
            "--reuse-models: {} was trained {what} than this run asks for; remove it or run \
             without --reuse-models",
            out.display()
        )
    };
    let (sha, train, stats, model) = match (loaded, req.class) {
        (Policy::Mlp(p), PolicyClass::Mlp) => {
            if p.sidecar.mlp != req.mlp_spec() {
                return Err(differs("with another MLP layout"));
            }
            let s = p.sidecar;
            let model = ModelSpec::Mlp { mlp: s.mlp };
            (s.dataset_sha256, s.train, s.stats, model)
        }
        (Policy::Dp(p), PolicyClass::Dp) => {
            let mut p = *p;
            let want = req.dp_spec();
            let mut trained = p.sidecar.dp.clone();
            trained.action_horizon = want.action_horizon;
            trained.replan_jump = want.replan_jump;
            if trained != want {
                return Err(differs("with another Diffusion Policy network"));
            }
            if p.sidecar.dp != want {
                p.sidecar.dp = want;
                p.save(out)?;
            }
            let s = p.sidecar;
            let model = ModelSpec::Dp {
                dp: s.dp,
                parameters: s.parameters,
            };
            (s.dataset_sha256, s.train, s.stats, model)
        }
        (_, class) => {
            return Err(differs(&format!(
                "as another class (wanted {})",
                class.name()
            )));
        }
    };
    if sha != dataset_sha {
        return Err(differs("on another dataset"));
    }
    // Under a step budget the pass count is not a setting (`vfaug train --steps` records its
    // default epochs, `reproduce` one).
    let mut want = req.train_spec();
    if want.steps.is_some() && train.steps == want.steps {
        want.epochs = train.epochs;
    }
    if train != want {
        return Err(differs(
            "with other training settings (steps, epochs or seed)",
        ));
    }
    let epochs = train.schedule(stats.samples).1;
    Ok(Some(TrainReport {
        policy: req.class.name(),
        samples: stats.samples,
        epochs,
        steps: stats.steps,
        first_epoch_loss: stats.epoch_loss.first().copied(),
        final_loss: stats.epoch_loss.last().copied(),
        // The training's own time, from the epochs it recorded.
        seconds: stats.epoch_seconds.iter().sum(),
        seconds_per_epoch_median: crate::util::stats::median(&stats.epoch_seconds),
        out: out.display().to_string(),
        model,
        reused: true,
    }))
}
