//! Evaluating a controller (a trained policy, the scripted grasp or the field) under cube
//! re-placement: cells of episodes per perturbation step or event trigger, with Wilson intervals.

use crate::Context;
use crate::exec::{Executor, Target};
use crate::util::progress;
use serde_json::json;
use vfaug_policy::Policy;
use vfaug_protocol::Config;
use vfaug_protocol::layout::{ACTION_DIM, LAYOUT_VERSION, OBS_DIM};
use vfaug_worker::eval::{EvalOutcome, Perturbation, Phase, Trigger};
use vfaug_worker::job::{EvalSpec, JobKind};

/// The statistics of one evaluation cell (controller × step).
#[derive(Debug, Clone, Default)]
pub struct Cell {
    /// Re-placement step (fixed-step triggers; 0 for event triggers).
    pub step: u32,
    /// When the re-placement happened.
    pub trigger: Option<Trigger>,
    /// Episodes.
    pub episodes: u64,
    /// Successful episodes.
    pub successes: u64,
    /// Episodes whose re-placement came before the grasp.
    pub perturbed: u64,
    /// Of those, successful.
    pub perturbed_successes: u64,
    /// Re-placements by phase (approach, descend, grasp, lifted, finished before t).
    pub phases: [u64; 5],
    /// The control steps at which the really-perturbing re-placements happened.
    pub fired_at: Vec<u32>,
    /// The task's horizon (control steps), for the steps left after a re-placement.
    pub horizon: u32,
    /// Every episode's outcome, in episode order.
    pub outcomes: Vec<EvalOutcome>,
}

impl Cell {
    /// An empty cell for `trigger`.
    pub fn new(trigger: Trigger) -> Self {
        Self {
            step: match trigger {
                Trigger::Step(t) => t,
                _ => 0,
            },
            trigger: Some(trigger),
            ..Default::default()
        }
    }

    /// Runs the evaluation episodes `target` of `kind` on `exec` and counts them.
    pub fn run(
        &mut self,
        cfg: &Config,
        exec: &mut dyn Executor,
        seed: u64,
        kind: &JobKind,
        target: Target,
        pb: &indicatif::ProgressBar,
    ) -> crate::Result<()> {
        self.horizon = cfg.task.horizon;
        exec.run(cfg, seed, kind, target, &mut |r| {
            if let Some(o) = r.eval {
                self.add(&o);
            }
            pb.inc(1);
            Ok(())
        })?;
        Ok(())
    }

    /// Counts one episode.
    pub fn add(&mut self, o: &EvalOutcome) {
        self.episodes += 1;
        self.successes += o.success as u64;
        self.perturbed += o.perturbed as u64;
        self.perturbed_successes += (o.perturbed && o.success) as u64;
        self.phases[o.phase as usize] += 1;
        if let (true, Some(t)) = (o.perturbed, o.fired_at) {
            self.fired_at.push(t);
        }
        self.outcomes.push(*o);
    }

    /// Adds the counts of another cell of the same trigger (another training seed's).
    pub fn merge(&mut self, o: &Cell) {
        self.episodes += o.episodes;
        self.successes += o.successes;
        self.perturbed += o.perturbed;
        self.perturbed_successes += o.perturbed_successes;
        for (a, b) in self.phases.iter_mut().zip(o.phases) {
            *a += b;
        }
        self.fired_at.extend_from_slice(&o.fired_at);
        self.outcomes.extend_from_slice(&o.outcomes);
    }

    /// Every episode's outcome, in episode order (`vfaug eval --per-episode`).
    pub fn outcomes_json(&self) -> serde_json::Value {
        self.outcomes
            .iter()
            .enumerate()
            .map(|(i, o)| {
                json!({
                    "index": i, "success": o.success, "perturbed": o.perturbed,
                    "phase": o.phase.name(), "fired_at": o.fired_at, "steps": o.steps,
                })
            })
            .collect()
    }

    /// JSON of the cell.
    pub fn json(&self) -> serde_json::Value {
        let rate = |k: u64, n: u64| {
            if n == 0 {
                f64::NAN
            } else {
                k as f64 / n as f64
            }
        };
        let (lo, hi) = crate::util::stats::wilson(self.successes, self.episodes);
        let (plo, phi) = crate::util::stats::wilson(self.perturbed_successes, self.perturbed);
        // Nearest-rank quantiles of the re-placement step over the really perturbed episodes.
        let mut fired = self.fired_at.clone();
        fired.sort_unstable();
        let q = |p: f64| {
            (!fired.is_empty()).then(|| fired[((p * (fired.len() - 1) as f64).round()) as usize])
        };
        let left = |t: Option<u32>| t.map(|t| self.horizon.saturating_sub(t));
        let names = [
            Phase::Approach,
            Phase::Descend,
            Phase::Grasp,
            Phase::Lifted,
            Phase::Finished,
        ];
        json!({
            "step": self.step,
            "trigger": self.trigger.map_or(format!("t={}", self.step), Trigger::name),
            "episodes": self.episodes,
            "successes": self.successes,
            "success_rate": rate(self.successes, self.episodes),
            "ci_low": lo,
            "ci_high": hi,
            "perturbed_episodes": self.perturbed,
            "perturbed_successes": self.perturbed_successes,
            "perturbed_success_rate": rate(self.perturbed_successes, self.perturbed),
            "perturbed_ci_low": plo,
            "perturbed_ci_high": phi,
            "fired_step_median": q(0.5),
            "fired_step_max": q(1.0),
            "horizon": self.horizon,
            "steps_left_median": left(q(0.5)),
            "steps_left_min": left(q(1.0)),
            "phases": names.iter().map(|p| (p.name().to_string(), json!(self.phases[*p as usize]))).collect::<serde_json::Map<_, _>>(),
        })
    }
}

/// Evaluates a controller under each trigger with `episodes` episodes each.
pub fn evaluate(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    controller: &EvalSpec,
    triggers: &[Trigger],
    episodes: u64,
    quiet: bool,
) -> crate::Result<Vec<Cell>> {
    let pb = progress::bar(triggers.len() as u64 * episodes, "episodes", quiet);
    let mut cells = Vec::new();
    for &tr in triggers {
        let mut cell = Cell::new(tr);
        let kind = JobKind::Eval {
            controller: controller.clone(),
            perturbation: Perturbation::on(tr),
        };
        cell.run(cfg, exec, seed, &kind, Target::Attempts(episodes), &pb)?;
        cells.push(cell);
    }
    pb.finish_and_clear();
    Ok(cells)
}

/// How many episodes a cell runs: at least `min_perturbed` really perturbed ones, stopping at
/// `max_episodes` (a controller that is past the grasp when the trigger fires may never get
/// there; the cell then reports what it has).
#[derive(Debug, Clone, Copy)]
pub struct CellBudget {
    /// Really perturbed episodes wanted.
    pub min_perturbed: u64,
    /// Episodes at most.
    pub max_episodes: u64,
}

/// Evaluates `controller` under `pert` in batches of consecutive episodes until the budget is
/// met. The batches depend only on the counts so far, so the cell is deterministic.
pub fn evaluate_until(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    controller: &EvalSpec,
    pert: Perturbation,
    budget: CellBudget,
    pb: &indicatif::ProgressBar,
) -> crate::Result<Cell> {
    let mut cell = Cell::new(pert.trigger);
    let kind = JobKind::Eval {
        controller: controller.clone(),
        perturbation: pert,
    };
    while cell.perturbed < budget.min_perturbed && cell.episodes < budget.max_episodes {
        let missing = budget.min_perturbed - cell.perturbed;
        // Expect the share perturbed so far (optimistically 1 at first), with some slack.
        let share = if cell.episodes == 0 {
            1.0
        } else {
            (cell.perturbed as f64 / cell.episodes as f64).max(0.05)
        };
        let want = ((missing as f64 / share) * 1.1).ceil() as u64;
        let n = want.max(8).min(budget.max_episodes - cell.episodes);
        let start = cell.episodes;
        let target = Target::Range {
            start,
            end: start + n,
        };
        cell.run(cfg, exec, seed, &kind, target, pb)?;
    }
    Ok(cell)
}

pub fn controller_of(model: &str) -> crate::Result<EvalSpec> {
    Ok(match model {
        "scripted" => EvalSpec::Scripted,
        "field" => EvalSpec::Field,
        dir => {
            let p = std::fs::canonicalize(dir)
                .with_context(|| format!("{dir}: no such checkpoint directory"))?;
            // Fail here, with the reason, rather than in every worker.
            let policy = Policy::load(&p, LAYOUT_VERSION)?;
            crate::ensure!(
                policy.dims() == (OBS_DIM, ACTION_DIM),
                "{dir}: a policy of {:?} (observation, action) floats; this task has {:?}",
                policy.dims(),
                (OBS_DIM, ACTION_DIM)
            );
            EvalSpec::Model(p)
        }
    })
}

/// Appends one results.json entry per cell.
pub fn record(results: &mut Vec<serde_json::Value>, dataset: &str, policy: &str, cells: &[Cell]) {
    for c in cells {
        let mut j = c.json();
        j["dataset"] = json!(dataset);
        j["policy"] = json!(policy);
        results.push(j);
    }
}
