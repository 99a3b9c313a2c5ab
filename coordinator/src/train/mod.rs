//! Layer 3: policies on the datasets. `vfaug train` here; `vfaug eval` (cells of episodes under
//! object re-placement, on the pool) in [`eval`].

mod dp_choice;
pub mod eval;
pub mod reuse;
pub mod trace;

use crate::util::progress;
use serde::Serialize;
use std::path::Path;
use std::time::Instant;
use vfaug_policy::{DpSpec, MlpSpec, Policy, Samples, TrainSpec};
use vfaug_protocol::episodes::Episode;
use vfaug_protocol::layout::{ACTION_DIM, LAYOUT_VERSION, OBS_DIM};

pub use dp_choice::DpChoice;

/// A policy class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PolicyClass {
    /// MLP behaviour cloning.
    Mlp,
    /// Diffusion Policy.
    Dp,
}

impl PolicyClass {
    /// Its name in checkpoints and results ("mlp", "dp").
    pub fn name(self) -> &'static str {
        match self {
            Self::Mlp => "mlp",
            Self::Dp => "dp",
        }
    }

    /// Optimizer steps a class trains for when neither steps nor epochs are asked for: Table
    /// I's budget (`vfaug reproduce`), which `vfaug train` uses too, so a newcomer's model is
    /// trained as the published numbers were. The Diffusion Policy's 15,000: on the `object`
    /// data, 5,000 left "rnd" at 0.82 at t = 0 and "w/ aug" at 0.75 under the pre-grasp
    /// trigger; 10,000 gave 0.96 and 0.86 (3 seeds each); 15,000 reaches the MLP's pre-grasp
    /// success (596/600, 6 seeds) (`docs/policies.md`).
    pub fn default_steps(self) -> usize {
        match self {
            Self::Mlp => 10_000,
            Self::Dp => 15_000,
        }
    }
}

/// A training budget: optimizer steps (the same for every dataset), or passes over the data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Budget {
    /// Optimizer steps in all.
    Steps(usize),
    /// Passes over the data.
    Epochs(usize),
}

impl Budget {
    /// `--epochs` if given, else `--steps`, else `default` steps.
    pub fn of(epochs: Option<usize>, steps: Option<usize>, default: usize) -> Self {
        match (epochs, steps) {
            (Some(e), _) => Budget::Epochs(e),
            (None, s) => Budget::Steps(s.unwrap_or(default)),
        }
    }

    /// The steps or the passes.
    pub fn count(self) -> usize {
        match self {
            Budget::Steps(n) | Budget::Epochs(n) => n,
        }
    }

    /// The step budget, if it is one.
    pub fn steps(self) -> Option<usize> {
        match self {
            Budget::Steps(n) => Some(n),
            Budget::Epochs(_) => None,
        }
    }

    /// The passes (1 for a step budget, which the schedule then ignores).
    pub fn epochs(self) -> usize {
        match self {
            Budget::Epochs(n) => n,
            Budget::Steps(_) => 1,
        }
    }

    /// As recorded in results files.
    pub fn json(self) -> serde_json::Value {
        match self {
            Budget::Steps(n) => serde_json::json!({"steps": n}),
            Budget::Epochs(n) => serde_json::json!({"epochs": n}),
        }
    }
}

/// Behaviour-cloning samples of every episode in a dataset.
pub fn samples_of(episodes: &[Episode]) -> Samples {
    let mut s = Samples {
        obs_dim: OBS_DIM,
        act_dim: ACTION_DIM,
        ..Default::default()
    };
    for e in episodes {
        for (o, a) in e.obs.iter().zip(&e.actions) {
            s.obs.extend_from_slice(o);
            s.act.extend_from_slice(a);
        }
        let end = s.act.len() / ACTION_DIM;
        if s.episode_ends.last() != Some(&end) {
            s.episode_ends.push(end);
        }
    }
    s
}

/// Observations the MLP sees by default: a history of 2 measured no better on "w/o aug" (t = 0:
/// 0.62 vs 0.60 of 50), so the plain BC baseline stays.
pub const MLP_OBS_HORIZON: usize = 1;

/// The Diffusion Policy's training settings here (see `docs/policies.md` for why).
pub fn dp_train_spec(epochs: usize, steps: Option<usize>, seed: u64) -> TrainSpec {
    TrainSpec {
        epochs,
        steps,
        batch: 256,
        lr: 1e-3,
        weight_decay: 1e-6,
        seed,
        history_jump: None,
    }
}

/// What to train.
#[derive(Debug, Clone)]
pub struct TrainRequest {
    /// Policy class.
    pub class: PolicyClass,
    /// Passes over the data (when `steps` is not set).
    pub epochs: usize,
    /// Optimizer steps in all: the budget that arms of one comparison share.
    pub steps: Option<usize>,
    /// Seed of initialisation, batch order and noise.
    pub seed: u64,
    /// Observation history (default per class when `None`).
    pub obs_horizon: Option<usize>,
    /// Diffusion Policy: network and training choices.
    pub dp: DpChoice,
    /// Diffusion Policy: optimizer steps after which the EMA weights are saved as well, to
    /// `out/snapshots/STEP/` (a learning curve from one run).
    pub snapshots: Vec<usize>,
    /// Peak learning rate (default per class when `None`).
    pub lr: Option<f64>,
}

impl TrainRequest {
    /// The optimizer's settings this request trains with (as the checkpoint records them).
    pub fn train_spec(&self) -> TrainSpec {
        let class = match self.class {
            PolicyClass::Mlp => TrainSpec {
                epochs: self.epochs,
                steps: self.steps,
                seed: self.seed,
                ..Default::default()
            },
            PolicyClass::Dp => TrainSpec {
                history_jump: self.dp.jump(),
                ..dp_train_spec(self.epochs, self.steps, self.seed)
            },
        };
        TrainSpec {
            lr: self.lr.unwrap_or(class.lr),
            ..class
        }
    }

    /// The MLP's layout for this request.
    pub fn mlp_spec(&self) -> MlpSpec {
        MlpSpec {
            obs_dim: OBS_DIM,
            act_dim: ACTION_DIM,
            hidden: 256,
            layers: 3,
            obs_horizon: self.obs_horizon.unwrap_or(MLP_OBS_HORIZON),
        }
    }

    /// The Diffusion Policy's network and inference settings for this request.
    pub fn dp_spec(&self) -> DpSpec {
        self.dp.spec(self.obs_horizon.unwrap_or(2))
    }
}

/// Where the snapshot of step `step` of a training into `out` is saved.
pub fn snapshot_dir(out: &Path, step: usize) -> std::path::PathBuf {
    out.join("snapshots").join(step.to_string())
}

/// Trains a policy on a dataset file and saves it; returns its JSON summary. `multi` groups the
/// progress bars of trainings that run at once.
pub fn train_file(
    dataset: &Path,
    out: &Path,
    req: TrainRequest,
    multi: Option<&indicatif::MultiProgress>,
    quiet: bool,
) -> crate::Result<TrainReport> {
    let episodes = crate::dataset::mcap::load_episodes(dataset)?;
    crate::ensure!(
        !episodes.is_empty(),
        "{} holds no episodes",
        dataset.display()
    );
    let sha = crate::util::hash::sha256_file(dataset)?;
    let what = dataset
        .parent()
        .and_then(|p| p.file_name())
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    train_episodes(&episodes, &sha, &what, out, req, multi, quiet)
}

/// Trains a policy on `episodes` (from the dataset whose SHA-256 is `sha`, recorded in the
/// checkpoint) and saves it to `out`; `what` names it on the progress bar.
pub fn train_episodes(
    episodes: &[Episode],
    sha: &str,
    what: &str,
    out: &Path,
    req: TrainRequest,
    multi: Option<&indicatif::MultiProgress>,
    quiet: bool,
) -> crate::Result<TrainReport> {
    let TrainRequest {
        class,
        ref snapshots,
        ..
    } = req;
    crate::ensure!(!episodes.is_empty(), "no episodes to train {what} on");
    let data = samples_of(episodes);
    let train = req.train_spec();
    let mlp_spec = req.mlp_spec();
    let (total_steps, epochs) = train.schedule(data.len());
    let what = format!("{} {what}", class.name());
    let mut pb = progress::bar(total_steps as u64, &what, quiet);
    if let Some(m) = multi {
        pb = m.add(pb);
    }
    let on_step = |e: usize, _: usize, loss: f64| {
        pb.inc(1);
        pb.set_message(format!("{what} ep {e} loss {loss:.4}"));
    };
    let t0 = Instant::now();
    // Training does not poll for signals: one ends the process, even inside a study's region.
    let _unpolled = crate::util::signal::Unpolled::enter();
    let (stats, model) = match class {
        PolicyClass::Mlp => {
            let p = vfaug_policy::train_mlp(&data, mlp_spec, train, sha, LAYOUT_VERSION, on_step)?;
            p.save(out)?;
            (
                p.sidecar.stats.clone(),
                ModelSpec::Mlp {
                    mlp: p.sidecar.mlp.clone(),
                },
            )
        }
        PolicyClass::Dp => {
            let spec = req.dp_spec();
            let mut save =
                |p: vfaug_policy::DpPolicy| p.save(&snapshot_dir(out, p.sidecar.stats.steps));
            let snaps = vfaug_policy::Snapshots {
                at: snapshots,
                each: &mut save,
            };
            let p = vfaug_policy::train_dp_snapshots(
                &data,
                spec,
                train,
                sha,
                LAYOUT_VERSION,
                on_step,
                snaps,
            )?;
            p.save(out)?;
            (
                p.sidecar.stats.clone(),
                ModelSpec::Dp {
                    dp: p.sidecar.dp.clone(),
                    parameters: p.sidecar.parameters,
                },
            )
        }
    };
    pb.finish_and_clear();
    Ok(TrainReport {
        policy: class.name(),
        samples: stats.samples,
        epochs,
        steps: stats.steps,
        first_epoch_loss: stats.epoch_loss.first().copied(),
        final_loss: stats.epoch_loss.last().copied(),
        seconds: t0.elapsed().as_secs_f64(),
        seconds_per_epoch_median: crate::util::stats::median(&stats.epoch_seconds),
        out: out.display().to_string(),
        model,
        reused: false,
    })
}

/// The architecture a training produced (as its checkpoint's sidecar records it).
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum ModelSpec {
    /// The MLP's.
    Mlp {
        /// Its layout.
        mlp: vfaug_policy::MlpSpec,
    },
    /// The Diffusion Policy's.
    Dp {
        /// Its layout.
        dp: vfaug_policy::DpSpec,
        /// Trainable parameters.
        parameters: usize,
    },
}

/// What a training did.
#[derive(Debug, Clone, Serialize)]
pub struct TrainReport {
    /// Policy class (`mlp`, `dp`).
    pub policy: &'static str,
    /// Training samples.
    pub samples: usize,
    /// Passes over the samples (the last one cut short under a step budget).
    pub epochs: usize,
    /// Optimizer steps run.
    pub steps: usize,
    /// Mean loss of the first epoch.
    pub first_epoch_loss: Option<f64>,
    /// Mean loss of the last epoch.
    pub final_loss: Option<f64>,
    /// Wall time (s).
    pub seconds: f64,
    /// Median wall time of an epoch (s).
    pub seconds_per_epoch_median: f64,
    /// The checkpoint directory.
    pub out: String,
    /// The architecture.
    #[serde(flatten)]
    pub model: ModelSpec,
    /// Taken from an earlier run's checkpoint instead of trained (`--reuse-models`).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub reused: bool,
}

impl TrainReport {
    /// As JSON (keys sorted, as the results files have them).
    pub fn json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }

    /// The one-line summary: `loss a → b in s s (e epochs, t s an epoch)`.
    pub fn line(&self) -> String {
        format!(
            "loss {:.5} → {:.5} in {:.1} s ({} steps, {} epochs, {:.2} s an epoch)",
            self.first_epoch_loss.unwrap_or(f64::NAN),
            self.final_loss.unwrap_or(f64::NAN),
            self.seconds,
            self.steps,
            self.epochs,
            self.seconds_per_epoch_median
        )
    }
}

/// Saves into `out` a copy of the Diffusion Policy checkpoint in `dir` that executes `h` actions
/// of each chunk before planning again (the weights unchanged).
pub fn with_action_horizon(dir: &Path, h: usize, out: &Path) -> crate::Result<()> {
    let p = match Policy::load(dir, LAYOUT_VERSION)? {
        Policy::Dp(p) => p,
        Policy::Mlp(_) => crate::bail_usage!(
            "{}: an MLP checkpoint has no action horizon (it plans every step)",
            dir.display()
        ),
    };
    let mut p = *p;
    let pred = p.sidecar.dp.pred_horizon;
    crate::ensure_usage!(
        (1..=pred).contains(&h),
        "action horizon {h}: must be in 1..={pred}, the checkpoint's prediction horizon"
    );
    p.sidecar.dp.action_horizon = h;
    p.save(out)?;
    Ok(())
}

/// Trainings run at once: one per core (each is single-threaded).
pub fn train_threads(jobs: usize) -> usize {
    crate::util::cpu::cores().min(jobs).max(1)
}

/// Runs `f` on every item, [`train_threads`] at once, and returns the results in item order.
/// Each training is seeded and single-threaded, so the models do not depend on the schedule;
/// put the longest first.
pub fn run_parallel<T: Sync, R: Send>(
    items: &[T],
    f: impl Fn(&T, &indicatif::MultiProgress) -> R + Sync,
) -> Vec<R> {
    let threads = train_threads(items.len());
    let multi = indicatif::MultiProgress::new();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done: std::sync::Mutex<Vec<(usize, R)>> = Default::default();
    std::thread::scope(|sc| {
        for _ in 0..threads {
            sc.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(item) = items.get(i) else {
                        break;
                    };
                    let r = f(item, &multi);
                    done.lock().unwrap_or_else(|e| e.into_inner()).push((i, r));
                }
            });
        }
    });
    let mut done = done.into_inner().unwrap_or_else(|e| e.into_inner());
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}
