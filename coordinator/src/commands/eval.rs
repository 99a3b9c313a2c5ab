//! `vfaug eval`: a policy (or the scripted or field reference) under cube re-placement, cell by
//! cell.

use crate::Context;
use crate::train::eval::{Cell, controller_of, evaluate};
use crate::util::progress;
use serde_json::json;
use std::time::Instant;
use vfaug_worker::eval::Trigger;
use vfaug_worker::job::EvalSpec;

/// Options of `vfaug eval`.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Checkpoint directory, or `scripted` / `field` for the reference controllers.
    pub model: String,
    /// Control steps at which the cube is re-placed.
    pub perturb_steps: Vec<u32>,
    /// Event triggers evaluated as well: `pre-grasp` (the end effector first within 2 cm of the
    /// pre-grasp pose), `grasp` (of the grasp pose), `closing` (the fingers start closing).
    pub triggers: Vec<String>,
    /// Episodes per step.
    pub episodes: u64,
    /// List every episode's outcome in the JSON summary.
    pub per_episode: bool,
    /// Write the episodes' observations and actions into this directory ([`crate::train::trace`]).
    pub trace: Option<std::path::PathBuf>,
    /// Diffusion Policy: execute this many actions of each chunk instead of the checkpoint's.
    pub action_horizon: Option<usize>,
    /// Worker pool options.
    pub pool: crate::exec::Placement,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

fn print_cells(name: &str, cells: &[Cell], rep: &mut dyn crate::util::report::Report) {
    for c in cells {
        let (lo, hi) = crate::util::stats::wilson(c.successes, c.episodes);
        let p = if c.perturbed == 0 {
            "—".to_string()
        } else {
            format!(
                "{:.2} ({}/{})",
                c.perturbed_successes as f64 / c.perturbed as f64,
                c.perturbed_successes,
                c.perturbed
            )
        };
        rep.line(format!(
            "  {name:<14} {:<9} success {:.2} [{lo:.2}, {hi:.2}] ({}/{}); really perturbed (cube \
             not yet grasped): {p}; phases approach/descend/grasp/lifted/not-fired {:?}",
            c.trigger.map_or(format!("t={}", c.step), Trigger::name),
            c.successes as f64 / c.episodes.max(1) as f64,
            c.successes,
            c.episodes,
            c.phases
        ));
    }
}

/// The `vfaug eval` command.
pub fn run(args: &EvalOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    let cfg = &args.run.cfg;
    crate::ensure_usage!(args.episodes > 0, "--episodes must be at least 1");
    let steps = &args.perturb_steps;
    crate::ensure_usage!(
        !steps.is_empty() || !args.triggers.is_empty(),
        "nothing to evaluate: --perturb-steps is empty and no --triggers are given"
    );
    for &t in steps {
        crate::ensure_usage!(
            t < cfg.task.horizon,
            "--perturb-steps {t}: must be below the horizon ({})",
            cfg.task.horizon
        );
    }
    let mut triggers: Vec<Trigger> = steps.iter().map(|&t| Trigger::Step(t)).collect();
    for name in &args.triggers {
        match Trigger::parse(name) {
            Some(t @ (Trigger::PreGrasp | Trigger::Grasp | Trigger::Closing)) => triggers.push(t),
            _ => crate::bail!(
                "--triggers {name}: expected pre-grasp, grasp or closing (steps go in --perturb-steps)"
            ),
        }
    }
    let mut controller = controller_of(&args.model).context("--model")?;
    // Held until the evaluation is done: the workers load the copy by path.
    let _copy = match (args.action_horizon, &controller) {
        (None, _) => None,
        (Some(h), EvalSpec::Model(dir)) => {
            let copy = ActionHorizonCopy::new(dir, h)
                .with_context(|| format!("--action-horizon {h} for --model {}", args.model))?;
            controller = EvalSpec::Model(copy.dir.clone());
            Some(copy)
        }
        (Some(_), _) => crate::bail_usage!(
            "--action-horizon: applies to a Diffusion Policy checkpoint, not to --model {}",
            args.model
        ),
    };
    let seed = args.run.seed;
    let t0 = Instant::now();
    let (cells, workers) = if let Some(dir) = &args.trace {
        crate::train::trace::check_dir(dir).context("--trace")?;
        let pb = progress::bar(
            triggers.len() as u64 * args.episodes,
            "episodes",
            args.run.quiet,
        );
        let traced = crate::train::trace::evaluate_traced(
            cfg,
            seed,
            &controller,
            &triggers,
            args.episodes,
            dir,
            &pb,
        )?;
        pb.finish_and_clear();
        let cells = traced
            .into_iter()
            .map(|(tr, outcomes)| {
                let mut c = Cell::new(tr);
                c.horizon = cfg.task.horizon;
                for o in &outcomes {
                    c.add(o);
                }
                c
            })
            .collect();
        (cells, 0)
    } else {
        let mut exec = args.pool.executor(cfg)?;
        let cells = evaluate(
            cfg,
            exec.as_mut(),
            seed,
            &controller,
            &triggers,
            args.episodes,
            args.run.quiet,
        )?;
        (cells, exec.workers())
    };
    rep.line(format!(
        "eval {} ({} episodes a step, seed {seed}, {:.1} s):",
        args.model,
        args.episodes,
        t0.elapsed().as_secs_f64()
    ));
    print_cells(&args.model, &cells, rep);
    rep.json(&json!({
        "model": args.model,
        "action_horizon": args.action_horizon,
        "seed": seed,
        "workers": workers,
        "seconds": t0.elapsed().as_secs_f64(),
        "steps": cells.iter().map(|c| {
            let mut j = c.json();
            if args.per_episode {
                j["per_episode"] = c.outcomes_json();
            }
            j
        }).collect::<Vec<_>>(),
    }));
    Ok(())
}

/// A temporary copy of a Diffusion Policy checkpoint that executes `h` actions of each chunk,
/// removed on drop: inference settings tried without touching the checkpoint.
struct ActionHorizonCopy {
    dir: std::path::PathBuf,
}

impl ActionHorizonCopy {
    fn new(dir: &std::path::Path, h: usize) -> crate::Result<Self> {
        static COPIES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = COPIES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let copy =
            std::env::temp_dir().join(format!("vfaug-eval-ah{h}-{}-{n}", std::process::id()));
        let me = Self { dir: copy };
        crate::train::with_action_horizon(dir, h, &me.dir)?;
        Ok(me)
    }
}

impl Drop for ActionHorizonCopy {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}
