//! `vfaug train`, `vfaug eval` and `vfaug reproduce`: policies on the datasets, evaluated under
//! object re-placement on the pool, and the paper's Table I.

use crate::cli::{EvalArgs, PolicyClass, ReproduceArgs, TrainArgs, Variant};
use crate::exec::{Executor, Target};
use crate::{util::output, util::progress};
use anyhow::Context;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vfaug_policy::{DpSpec, MlpSpec, Policy, Samples, TrainSpec};
use vfaug_protocol::layout::{ACTION_DIM, LAYOUT_VERSION, OBS_DIM};
use vfaug_protocol::{Config, episodes::Episode};
use vfaug_worker::eval::{EvalOutcome, Perturbation, Phase, Trigger};
use vfaug_worker::job::{EvalSpec, JobKind};

/// Wilson score interval (95 %) of `k` successes in `n` trials.
pub fn wilson(k: u64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z * ((p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt()) / d;
    ((c - h).max(0.0), (c + h).min(1.0))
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
pub fn dp_train_spec(epochs: usize, seed: u64) -> TrainSpec {
    TrainSpec {
        epochs,
        batch: 256,
        lr: 1e-3,
        weight_decay: 1e-6,
        seed,
    }
}

/// What to train.
#[derive(Debug, Clone, Copy)]
pub struct TrainRequest {
    /// Policy class.
    pub class: PolicyClass,
    /// Passes over the data.
    pub epochs: usize,
    /// Seed of initialisation, batch order and noise.
    pub seed: u64,
    /// Observation history (default per class when `None`).
    pub obs_horizon: Option<usize>,
}

/// Trains a policy on a dataset file and saves it; returns its JSON summary. `multi` groups the
/// progress bars of trainings that run at once.
pub fn train_file(
    dataset: &Path,
    out: &Path,
    req: TrainRequest,
    multi: Option<&indicatif::MultiProgress>,
    quiet: bool,
) -> anyhow::Result<serde_json::Value> {
    let episodes = crate::dataset::mcap::load_episodes(dataset)?;
    anyhow::ensure!(
        !episodes.is_empty(),
        "{} holds no episodes",
        dataset.display()
    );
    let sha = crate::generate::variant::sha256_file(dataset)?;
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
) -> anyhow::Result<serde_json::Value> {
    let TrainRequest {
        class,
        epochs,
        seed,
        obs_horizon,
    } = req;
    anyhow::ensure!(!episodes.is_empty(), "no episodes to train {what} on");
    let data = samples_of(episodes);
    let train = match class {
        PolicyClass::Mlp => TrainSpec {
            epochs,
            seed,
            ..Default::default()
        },
        PolicyClass::Dp => dp_train_spec(epochs, seed),
    };
    let steps = (data.len().div_ceil(train.batch) * epochs) as u64;
    let what = format!("{} {what}", class.name());
    let mut pb = progress::bar(steps, &what, quiet);
    if let Some(m) = multi {
        pb = m.add(pb);
    }
    let on_step = |e: usize, _: usize, loss: f64| {
        pb.inc(1);
        pb.set_message(format!("{what} ep {e} loss {loss:.4}"));
    };
    let t0 = Instant::now();
    let (stats, extra) = match class {
        PolicyClass::Mlp => {
            let spec = MlpSpec {
                obs_dim: OBS_DIM,
                act_dim: ACTION_DIM,
                hidden: 256,
                layers: 3,
                obs_horizon: obs_horizon.unwrap_or(MLP_OBS_HORIZON),
            };
            let p = vfaug_policy::train_mlp(&data, spec, train, sha, LAYOUT_VERSION, on_step)?;
            p.save(out)?;
            (p.sidecar.stats.clone(), json!({"mlp": p.sidecar.mlp}))
        }
        PolicyClass::Dp => {
            let spec = DpSpec {
                obs_horizon: obs_horizon.unwrap_or(2),
                ..DpSpec::new(OBS_DIM, ACTION_DIM)
            };
            let p = vfaug_policy::train_dp(&data, spec, train, sha, LAYOUT_VERSION, on_step)?;
            p.save(out)?;
            (
                p.sidecar.stats.clone(),
                json!({"dp": p.sidecar.dp, "parameters": p.sidecar.parameters}),
            )
        }
    };
    pb.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    let mut per_epoch = stats.epoch_seconds.clone();
    let mut j = json!({
        "policy": class.name(),
        "samples": stats.samples,
        "epochs": epochs,
        "first_epoch_loss": stats.epoch_loss.first(),
        "final_loss": stats.epoch_loss.last(),
        "seconds": secs,
        "seconds_per_epoch_median": crate::bench::median(&mut per_epoch),
        "out": out.display().to_string(),
    });
    if let (Some(o), Some(e)) = (j.as_object_mut(), extra.as_object()) {
        o.extend(e.clone());
    }
    Ok(j)
}

/// The `vfaug train` command.
pub fn train_cmd(args: &TrainArgs) -> anyhow::Result<()> {
    let epochs = args.epochs.unwrap_or(args.policy.default_epochs());
    anyhow::ensure!(epochs > 0, "--epochs must be at least 1");
    anyhow::ensure!(
        args.obs_horizon.is_none_or(|h| (1..=16).contains(&h)),
        "--obs-horizon must be in 1..=16"
    );
    output::check_writable(&args.out.join("policy.json"), args.force)?;
    let j = train_file(
        &args.dataset,
        &args.out,
        TrainRequest {
            class: args.policy,
            epochs,
            seed: args.seed,
            obs_horizon: args.obs_horizon,
        },
        None,
        args.common.quiet,
    )?;
    println!(
        "trained {} on {} samples for {} epochs: loss {:.5} → {:.5}, {:.1} s ({:.2} s an epoch) → {}",
        args.policy.name(),
        j["samples"],
        epochs,
        j["first_epoch_loss"].as_f64().unwrap_or(f64::NAN),
        j["final_loss"].as_f64().unwrap_or(f64::NAN),
        j["seconds"].as_f64().unwrap_or(0.0),
        j["seconds_per_epoch_median"].as_f64().unwrap_or(0.0),
        args.out.display()
    );
    if args.common.json {
        crate::print_json(&j)?;
    }
    Ok(())
}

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
    ) -> anyhow::Result<()> {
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
        let (lo, hi) = wilson(self.successes, self.episodes);
        let (plo, phi) = wilson(self.perturbed_successes, self.perturbed);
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
) -> anyhow::Result<Vec<Cell>> {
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
) -> anyhow::Result<Cell> {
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

pub fn controller_of(model: &str) -> anyhow::Result<EvalSpec> {
    Ok(match model {
        "scripted" => EvalSpec::Scripted,
        "field" => EvalSpec::Field,
        dir => {
            let p = std::fs::canonicalize(dir)
                .with_context(|| format!("--model {dir}: no such checkpoint directory"))?;
            // Fail here, with the reason, rather than in every worker.
            let policy = Policy::load(&p, LAYOUT_VERSION)?;
            anyhow::ensure!(
                policy.dims() == (OBS_DIM, ACTION_DIM),
                "--model {dir}: a policy of {:?} (observation, action) floats; this task has {:?}",
                policy.dims(),
                (OBS_DIM, ACTION_DIM)
            );
            EvalSpec::Model(p)
        }
    })
}

fn print_cells(name: &str, cells: &[Cell]) {
    for c in cells {
        let (lo, hi) = wilson(c.successes, c.episodes);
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
        println!(
            "  {name:<14} {:<9} success {:.2} [{lo:.2}, {hi:.2}] ({}/{}); really perturbed (cube \
             not yet grasped): {p}; phases approach/descend/grasp/lifted/not-fired {:?}",
            c.trigger.map_or(format!("t={}", c.step), Trigger::name),
            c.successes as f64 / c.episodes.max(1) as f64,
            c.successes,
            c.episodes,
            c.phases
        );
    }
}

/// The `vfaug eval` command.
pub fn eval_cmd(args: &EvalArgs) -> anyhow::Result<()> {
    let cfg = crate::load_config(args.common.config.as_deref())?;
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    let steps = &args.perturb_steps;
    anyhow::ensure!(!steps.is_empty(), "--perturb-steps needs at least one step");
    for &t in steps {
        anyhow::ensure!(
            t < cfg.task.horizon,
            "--perturb-steps {t}: must be below the horizon ({})",
            cfg.task.horizon
        );
    }
    let mut triggers: Vec<Trigger> = steps.iter().map(|&t| Trigger::Step(t)).collect();
    for name in &args.triggers {
        match Trigger::parse(name) {
            Some(t @ (Trigger::PreGrasp | Trigger::Grasp | Trigger::Closing)) => triggers.push(t),
            _ => anyhow::bail!(
                "--triggers {name}: expected pre-grasp, grasp or closing (steps go in --perturb-steps)"
            ),
        }
    }
    let controller = controller_of(&args.model)?;
    let seed = args.seed.unwrap_or(cfg.run.seed);
    let mut exec = args.pool.executor(&cfg)?;
    let t0 = Instant::now();
    let cells = evaluate(
        &cfg,
        exec.as_mut(),
        seed,
        &controller,
        &triggers,
        args.episodes,
        args.common.quiet,
    )?;
    let workers = exec.workers();
    drop(exec);
    println!(
        "eval {} ({} episodes a step, seed {seed}, {:.1} s):",
        args.model,
        args.episodes,
        t0.elapsed().as_secs_f64()
    );
    print_cells(&args.model, &cells);
    if args.common.json {
        crate::print_json(&json!({
            "model": args.model,
            "seed": seed,
            "workers": workers,
            "seconds": t0.elapsed().as_secs_f64(),
            "steps": cells.iter().map(Cell::json).collect::<Vec<_>>(),
        }))?;
    }
    Ok(())
}

/// The paper's Table I (success rates), for the printout.
const PAPER: [(&str, [f64; 3]); 6] = [
    ("MLP w/o aug", [1.0, 0.15, 0.0]),
    ("MLP w/ aug", [1.0, 0.6, 0.35]),
    ("MLP rnd", [1.0, 0.6, 0.3]),
    ("DP w/o aug", [1.0, 0.8, 0.3]),
    ("DP w/ aug", [1.0, 0.95, 0.6]),
    ("DP rnd", [1.0, 0.95, 0.9]),
];

/// The `vfaug reproduce` command.
pub fn reproduce_cmd(args: &ReproduceArgs) -> anyhow::Result<()> {
    if args.study == crate::cli::Study::Sampling {
        return crate::studies::sampling::sampling_cmd(args);
    }
    let mut cfg = crate::load_config(args.common.config.as_deref())?;
    let (episodes, epochs, dp_epochs) = if args.quick {
        cfg.dataset.demos = 20;
        cfg.dataset.rollouts = 50;
        cfg.dataset.rnd_demos = 70;
        (
            args.episodes.unwrap_or(20),
            args.epochs.unwrap_or(5),
            args.dp_epochs.unwrap_or(2),
        )
    } else {
        (
            args.episodes.unwrap_or(100),
            args.epochs.unwrap_or(40),
            args.dp_epochs.unwrap_or(PolicyClass::Dp.default_epochs()),
        )
    };
    anyhow::ensure!(
        epochs > 0 && dp_epochs > 0,
        "--epochs and --dp-epochs must be at least 1"
    );
    anyhow::ensure!(
        !args.policies.is_empty(),
        "--policies needs at least one class"
    );
    cfg.validate()?;
    let steps = [0u32, 30, 70];
    let seed = args.seed.unwrap_or(cfg.run.seed);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let t0 = Instant::now();
    let mut exec = args.pool.executor(&cfg)?;
    let mut results = Vec::new();
    let mut rows: Vec<(String, Vec<Cell>)> = Vec::new();
    let mut train_log = Vec::new();
    // 1. The three datasets, on the pool.
    let mut datasets = Vec::new();
    for variant in [Variant::WoAug, Variant::WAug, Variant::Rnd] {
        let tag = match variant {
            Variant::WoAug => "wo-aug",
            Variant::WAug => "w-aug",
            Variant::Rnd => "rnd",
        };
        let dir = args.out.join("datasets").join(tag);
        std::fs::create_dir_all(&dir)?;
        let path = dir.join("dataset.mcap");
        let g = crate::generate::variant::build_variant(
            &cfg,
            exec.as_mut(),
            seed,
            variant,
            &path,
            args.common.quiet,
            true,
        )?;
        println!(
            "dataset {} ({}): {} trajectories, {} transitions",
            variant.name(),
            tag,
            g.counts.episodes(),
            g.counts.transitions
        );
        datasets.push((variant, tag, path));
    }
    // 2. Every model, one training per core at once (each is single-threaded and seeded, so
    //    the models do not depend on the schedule); the longest first.
    let mut jobs = Vec::new();
    for &class in args.policies.iter().rev() {
        for (variant, tag, path) in &datasets {
            let model = args
                .out
                .join("models")
                .join(format!("{tag}-{}", class.name()));
            let ep = match class {
                PolicyClass::Mlp => epochs,
                PolicyClass::Dp => dp_epochs,
            };
            jobs.push((*variant, class, path.clone(), model, ep));
        }
    }
    let threads = train_threads(jobs.len());
    let t_train = Instant::now();
    let trained = run_parallel(&jobs, |(_, class, path, model, ep), multi| {
        let req = TrainRequest {
            class: *class,
            epochs: *ep,
            seed,
            obs_horizon: None,
        };
        train_file(path, model, req, Some(multi), args.common.quiet)
    });
    println!(
        "trained {} models in {:.1} min on {threads} threads",
        jobs.len(),
        t_train.elapsed().as_secs_f64() / 60.0
    );
    for ((variant, class, _, _, ep), r) in jobs.iter().zip(trained) {
        let tj = r?;
        println!(
            "  {} {}: loss {:.5} → {:.5} in {:.1} s ({ep} epochs, {:.1} s an epoch)",
            class.name(),
            variant.name(),
            tj["first_epoch_loss"].as_f64().unwrap_or(f64::NAN),
            tj["final_loss"].as_f64().unwrap_or(f64::NAN),
            tj["seconds"].as_f64().unwrap_or(0.0),
            tj["seconds_per_epoch_median"].as_f64().unwrap_or(0.0),
        );
        train_log.push(json!({"dataset": variant.name(), "train": tj}));
    }
    // 3. Evaluation on the pool, in Table I's order, then the reference controllers.
    let mut evals = Vec::new();
    for &class in &args.policies {
        for (variant, tag, _) in &datasets {
            let name = class.name();
            let model = args.out.join("models").join(format!("{tag}-{name}"));
            let spec = EvalSpec::Model(std::fs::canonicalize(&model)?);
            let row = format!("{} {}", name.to_uppercase(), variant.name());
            evals.push((variant.name(), name, row, spec));
        }
    }
    for (name, spec) in [("scripted", EvalSpec::Scripted), ("field", EvalSpec::Field)] {
        evals.push(("reference", name, format!("{name} (ref)"), spec));
    }
    for (dataset, policy, row, spec) in evals {
        let t_eval = Instant::now();
        let triggers: Vec<Trigger> = steps.iter().map(|&t| Trigger::Step(t)).collect();
        let cells = evaluate(
            &cfg,
            exec.as_mut(),
            seed,
            &spec,
            &triggers,
            episodes,
            args.common.quiet,
        )?;
        println!(
            "  {row}: evaluated in {:.1} s",
            t_eval.elapsed().as_secs_f64()
        );
        record(&mut results, dataset, policy, &cells);
        rows.push((row, cells));
    }
    drop(exec);
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "\nTable I — success under cube re-placement at step t ({episodes} episodes a cell, 95 % Wilson intervals; paper in parentheses)"
    );
    println!(
        "{:<18} {:>28} {:>28} {:>28}",
        "", "t = 0", "t = 30", "t = 70"
    );
    for (name, cells) in &rows {
        let paper = PAPER.iter().find(|(n, _)| n == name).map(|p| p.1);
        let mut line = format!("{name:<18}");
        for (i, c) in cells.iter().enumerate() {
            let (lo, hi) = wilson(c.successes, c.episodes);
            let r = c.successes as f64 / c.episodes.max(1) as f64;
            let pp = paper.map_or("    ".to_string(), |p| format!("({:.2})", p[i]));
            line += &format!(" {:>28}", format!("{r:.2} [{lo:.2},{hi:.2}] {pp}"));
        }
        println!("{line}");
        let mut pl = format!("{:<18}", "  perturbed");
        for c in cells {
            let r = if c.perturbed == 0 {
                f64::NAN
            } else {
                c.perturbed_successes as f64 / c.perturbed as f64
            };
            pl += &format!(
                " {:>28}",
                format!("{r:.2} ({}/{})", c.perturbed_successes, c.perturbed)
            );
        }
        println!("{pl}");
    }
    println!("wall time {:.1} min", secs / 60.0);
    let res = json!({
        "seed": seed,
        "quick": args.quick,
        "episodes": episodes,
        "epochs": {"mlp": epochs, "dp": dp_epochs},
        "seconds": secs,
        "training": train_log,
        "cells": results,
    });
    let text = serde_json::to_string_pretty(&res)?;
    vfaug_protocol::episodes::write_atomic(&args.out.join("results.json"), text.as_bytes())?;
    plot_results(&args.out.join("table1.png"), &rows, &steps)?;
    println!(
        "wrote {} and {}",
        args.out.join("results.json").display(),
        args.out.join("table1.png").display()
    );
    Ok(())
}

/// Trainings run at once: one per core (each is single-threaded).
pub fn train_threads(jobs: usize) -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(jobs)
        .max(1)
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

/// Appends one results.json entry per cell.
pub fn record(results: &mut Vec<serde_json::Value>, dataset: &str, policy: &str, cells: &[Cell]) {
    for c in cells {
        let mut j = c.json();
        j["dataset"] = json!(dataset);
        j["policy"] = json!(policy);
        results.push(j);
    }
}

fn plot_results(path: &PathBuf, rows: &[(String, Vec<Cell>)], steps: &[u32]) -> anyhow::Result<()> {
    use plotters::prelude::*;
    crate::util::plot::register_font()?;
    let tmp = path.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, (1000, 650)).into_drawing_area();
        root.fill(&WHITE)?;
        let max_t = steps.iter().copied().max().unwrap_or(70) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption("Success vs. cube re-placement step", ("sans-serif", 24))
            .margin(20)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d(-2.0..max_t + 2.0, 0.0..1.05)?;
        chart
            .configure_mesh()
            .x_desc("re-placement step t")
            .y_desc("success rate")
            .light_line_style(WHITE)
            .label_style(("sans-serif", 16))
            .draw()?;
        for (i, (name, cells)) in rows.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let pts: Vec<(f64, f64)> = cells
                .iter()
                .map(|c| (c.step as f64, c.successes as f64 / c.episodes.max(1) as f64))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            for c in cells {
                let (lo, hi) = wilson(c.successes, c.episodes);
                let x = c.step as f64;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(x, lo), (x, hi)],
                    color.stroke_width(1),
                )))?;
            }
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .draw()?;
        root.present()?;
    }
    std::fs::rename(&tmp, path)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::wilson;

    #[test]
    fn wilson_interval_known_values() {
        // 8/10: Wilson 95 % interval [0.490, 0.943].
        let (lo, hi) = wilson(8, 10);
        assert!(
            (lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson(0, 20);
        assert!(lo == 0.0 && (hi - 0.1611).abs() < 1e-3, "{hi}");
    }
}
