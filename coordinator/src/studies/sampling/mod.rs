//! `vfaug reproduce --study sampling`: which perturbation-sampling strategy gives the best
//! recovery data, measured honestly.
//!
//! 1. **Equal budget.** Every strategy (`around`, `uniform`, `object`, `on-policy`) and the
//!    randomized-start baseline `rnd` at the same total: the same home demonstrations plus the
//!    same number of recovery trajectories (for `rnd`, demonstrations from random starts). An
//!    MLP and a Diffusion Policy on each, evaluated at fixed steps and under the event triggers,
//!    each cell run until it holds `min_perturbed` really-perturbed episodes (or
//!    `max_episodes`), with Wilson intervals on the really-perturbed episodes.
//! 2. **Data efficiency.** Success at t = 70 of the MLP against the number of recovery
//!    trajectories, for the best strategy of (1), `around` and `rnd`. The smaller datasets are
//!    prefixes of the larger ones (items are deterministic), so the curve measures data, not
//!    luck of the draw.
//! 3. **Field ablations** on `around`: α, the gripper capture tolerance (and no gating at all),
//!    the approach cone's slope, the perturbation radius.
//!
//! Everything is seeded from the run seed; results.json, two plots and the printed tables are
//! the output.

mod plan;
mod report;

use crate::Context;
use crate::exec::{Executor, Target};
use crate::generate::demos::build_demo_set;
use crate::generate::sampling::{field_recoveries, on_policy_recoveries, try_field_recoveries};
use crate::studies::options::ReproduceOptions;
use crate::train::eval::{Cell, CellBudget, controller_of, evaluate_until};
use crate::train::{PolicyClass, TrainRequest, run_parallel, train_episodes};
use crate::util::progress;
use plan::{Arm, Plan, ablations, model_dir, recoveries_for};
use report::{plot_curve, plot_equal_budget, print_tables};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;
use vfaug_protocol::episodes::Episode;
use vfaug_protocol::{Config, Strategy};
use vfaug_worker::eval::{Perturbation, Trigger};
use vfaug_worker::job::EvalSpec;

/// One results.json entry: the cell with its strategy, dataset size and policy; `ci_low` and
/// `ci_high` are the Wilson interval of the really-perturbed success rate.
fn entry(strategy: &str, dataset_size: u64, policy: &str, c: &Cell) -> serde_json::Value {
    let mut j = c.json();
    let (lo, hi) = crate::util::stats::wilson(c.perturbed_successes, c.perturbed);
    j["all_ci_low"] = j["ci_low"].clone();
    j["all_ci_high"] = j["ci_high"].clone();
    j["ci_low"] = json!(lo);
    j["ci_high"] = json!(hi);
    j["strategy"] = json!(strategy);
    j["dataset_size"] = json!(dataset_size);
    j["policy"] = json!(policy);
    j
}

/// The configuration of an arm's rollouts.
fn arm_config(base: &Config, arm: Arm) -> Config {
    let mut c = base.clone();
    if let Arm::Strategy(s) = arm {
        c.field.strategy = s;
    }
    c
}

/// A model to train: (arm, recoveries, class) → directory.
struct Job {
    arm: String,
    seed: u64,
    size: u64,
    class: PolicyClass,
    dir: PathBuf,
    data: Vec<Episode>,
    sha: String,
}

fn train_jobs(
    jobs: &[Job],
    plan: &Plan,
    quiet: bool,
    log: &mut Vec<serde_json::Value>,
) -> crate::Result<()> {
    let t0 = Instant::now();
    let results = run_parallel(jobs, |j, multi| {
        let b = match j.class {
            PolicyClass::Mlp => plan.mlp_train,
            PolicyClass::Dp => plan.dp_train,
        };
        let req = TrainRequest {
            class: j.class,
            epochs: b.epochs(),
            steps: b.steps(),
            seed: j.seed,
            obs_horizon: None,
            dp: plan.dp,
            snapshots: Vec::new(),
            lr: None,
        };
        let what = format!("{} {}", j.arm, j.size);
        train_episodes(&j.data, &j.sha, &what, &j.dir, req, Some(multi), quiet)
    });
    for (j, r) in jobs.iter().zip(results) {
        let tj =
            r.with_context(|| format!("training {} on {} + {}", j.class.name(), j.arm, j.size))?;
        log.push(
            json!({"strategy": j.arm, "dataset_size": j.size, "seed": j.seed, "train": tj.json()}),
        );
    }
    crate::note!(
        "trained {} models in {:.1} min",
        jobs.len(),
        t0.elapsed().as_secs_f64() / 60.0
    );
    Ok(())
}

/// The `vfaug reproduce --study sampling` command.
pub fn run(
    args: &ReproduceOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let mut base = args.run.cfg.clone();
    let plan = Plan::new(args)?;
    base.field.strategy = Strategy::Around;
    base.field.on_policy.epochs = plan.on_policy_epochs;
    base.validate()?;
    let seed = args.run.seed;
    let quiet = args.run.quiet;
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let t0 = Instant::now();
    let mut timing = serde_json::Map::new();
    let mut lap = |name: &str, t: &mut Instant| {
        timing.insert(name.to_string(), json!(t.elapsed().as_secs_f64()));
        *t = Instant::now();
    };
    let mut t = Instant::now();

    // 1. Data: shared home demos; recoveries per arm (around and rnd up to the curve's end).
    let mut exec = args.pool.executor(&base)?;
    let demo_target = |n: u64| Target::Kept {
        n,
        limit: crate::generate::plan::demo_limit(n),
    };
    let pb = progress::bar(plan.demos, "demos", quiet);
    let (set, _, _) = build_demo_set(
        &base,
        exec.as_mut(),
        seed,
        demo_target(plan.demos),
        false,
        |_| Ok(()),
        || pb.inc(1),
    )?;
    pb.finish_and_clear();
    let demos = set.episodes;
    crate::ensure!(
        demos.len() as u64 == plan.demos,
        "only {} of {} demonstrations succeeded",
        demos.len(),
        plan.demos
    );
    let mut recs: BTreeMap<&'static str, Vec<Episode>> = BTreeMap::new();
    let pb = progress::bar(plan.curve_max(), "rnd demos", quiet);
    let (rnd, _, _) = build_demo_set(
        &base,
        exec.as_mut(),
        seed,
        demo_target(plan.curve_max()),
        true,
        |_| Ok(()),
        || pb.inc(1),
    )?;
    pb.finish_and_clear();
    recs.insert("rnd", rnd.episodes);
    recs.insert(
        "around",
        field_recoveries(&base, exec.as_mut(), seed, &demos, plan.curve_max(), quiet)?,
    );
    drop(exec);
    let mut on_policy_log = Vec::new();
    for s in [Strategy::Uniform, Strategy::Object, Strategy::OnPolicy] {
        let cfg = arm_config(&base, Arm::Strategy(s));
        let mut exec = args.pool.executor(&cfg)?;
        let eps = if s == Strategy::OnPolicy {
            let mut have = Vec::new();
            on_policy_log = on_policy_recoveries(
                &cfg,
                exec.as_mut(),
                seed,
                &demos,
                &mut have,
                plan.recoveries,
                plan.round_size,
                &out.join("on-policy-learners"),
                quiet,
            )?;
            have
        } else {
            // Half as many again: if this strategy's recoveries are shorter than `around`'s,
            // an arm equal in transitions needs more of them.
            let n = plan.recoveries + plan.recoveries / 2;
            field_recoveries(&cfg, exec.as_mut(), seed, &demos, n, quiet)?
        };
        recs.insert(s.name(), eps);
    }
    let arms = Arm::all();
    let mut datasets = Vec::new();
    let mut shas = BTreeMap::new();
    let mut transitions = BTreeMap::new();
    // Equal budget in transitions, not only in trajectories: every arm takes the recoveries (in
    // their order) whose transitions come closest to those of `around`'s first
    // `plan.recoveries` (the reference arm keeps exactly that many).
    let len = |eps: &[Episode]| eps.iter().map(|e| e.actions.len()).sum::<usize>();
    let want = len(&recs["around"][..(plan.recoveries as usize).min(recs["around"].len())]);
    let mut sizes: BTreeMap<&'static str, u64> = BTreeMap::new();
    for &arm in &arms {
        let r = &recs[arm.name()];
        let n = recoveries_for(r, want);
        sizes.insert(arm.name(), n as u64);
        let eps: Vec<&Episode> = demos.iter().chain(r.iter().take(n)).collect();
        let path = out.join("datasets").join(arm.name()).join("dataset.mcap");
        let render = args.pool.render_threads;
        let sha = report::write_dataset(&arm_config(&base, arm), seed, &path, &eps, render)?;
        let transitions_of: usize = eps.iter().map(|e| e.actions.len()).sum();
        rep.line(format!(
            "dataset {:<10} {} trajectories ({} demos + {} recoveries), {transitions_of} transitions",
            arm.name(),
            eps.len(),
            demos.len(),
            n
        ));
        datasets.push(json!({
            "strategy": arm.name(), "trajectories": eps.len(), "recoveries": n,
            "transitions": transitions_of,
            "transitions_vs_around": transitions_of as f64 / (len(&demos) + want).max(1) as f64,
            "sha256": sha, "path": path.display().to_string(),
        }));
        shas.insert(arm.name(), sha);
        transitions.insert(arm.name(), transitions_of);
    }
    lap("data_seconds", &mut t);

    // 2. Equal-budget models (the Diffusion Policies first: they take longest).
    let mut train_log = Vec::new();
    let models = out.join("models");
    let data_of = |recs: &BTreeMap<&'static str, Vec<Episode>>, arm: &str, n: u64| {
        demos
            .iter()
            .chain(recs[arm].iter().take(n as usize))
            .cloned()
            .collect::<Vec<Episode>>()
    };
    let mut jobs = Vec::new();
    for class in args.policies.iter().rev() {
        for &arm in arms.iter().filter(|a| plan.trains(*class, **a)) {
            for i in 0..plan.seeds {
                jobs.push(Job {
                    arm: arm.name().to_string(),
                    seed: seed + i,
                    size: sizes[arm.name()],
                    class: *class,
                    dir: model_dir(&models, arm.name(), *class, i),
                    data: data_of(&recs, arm.name(), sizes[arm.name()]),
                    sha: shas[arm.name()].clone(),
                });
            }
        }
    }
    train_jobs(&jobs, &plan, quiet, &mut train_log)?;
    drop(jobs);
    lap("train_equal_budget_seconds", &mut t);

    // 3. Evaluate them, and the field (privileged: it plans for the initial cube) for reference.
    let mut exec = args.pool.executor(&base)?;
    let mut equal = Vec::new();
    let mut equal_pooled = Vec::new();
    let mut table: Vec<(String, String, Vec<Cell>)> = Vec::new();
    let models_evaluated = args
        .policies
        .iter()
        .map(|&c| arms.iter().filter(|&&a| plan.trains(c, a)).count())
        .sum::<usize>();
    let n_cells = (models_evaluated + 1) * plan.triggers.len();
    let pb = progress::bar(
        n_cells as u64 * plan.mlp_budget.min_perturbed,
        "episodes",
        quiet,
    );
    let evaluate = |exec: &mut dyn Executor,
                    spec: &EvalSpec,
                    triggers: &[Trigger],
                    budget: CellBudget|
     -> crate::Result<Vec<Cell>> {
        triggers
            .iter()
            .map(|&tr| evaluate_until(&base, exec, seed, spec, Perturbation::on(tr), budget, &pb))
            .collect()
    };
    for class in &args.policies {
        for &arm in arms.iter().filter(|a| plan.trains(*class, **a)) {
            let budget = match class {
                PolicyClass::Mlp => plan.mlp_budget,
                PolicyClass::Dp => plan.dp_budget,
            };
            // Every training seed's model, on the same episodes; the table pools them.
            let mut pooled: Option<Vec<Cell>> = None;
            for i in 0..plan.seeds {
                let dir = model_dir(&models, arm.name(), *class, i);
                let spec = controller_of(&dir.display().to_string())?;
                let cells = evaluate(exec.as_mut(), &spec, &plan.triggers, budget)?;
                for c in &cells {
                    let mut e = entry(arm.name(), sizes[arm.name()], class.name(), c);
                    e["seed"] = json!(seed + i);
                    e["transitions"] = json!(transitions[arm.name()]);
                    equal.push(e);
                }
                match pooled.as_mut() {
                    Some(p) => p.iter_mut().zip(&cells).for_each(|(a, b)| a.merge(b)),
                    None => pooled = Some(cells),
                }
            }
            let cells = pooled.unwrap_or_default();
            for c in &cells {
                let mut e = entry(arm.name(), sizes[arm.name()], class.name(), c);
                e["seeds"] = json!((0..plan.seeds).map(|i| seed + i).collect::<Vec<_>>());
                e["transitions"] = json!(transitions[arm.name()]);
                equal_pooled.push(e);
            }
            table.push((class.name().to_uppercase(), arm.name().to_string(), cells));
        }
    }
    let field_cells = evaluate(
        exec.as_mut(),
        &EvalSpec::Field,
        &plan.triggers,
        plan.single_budget,
    )?;
    let references: Vec<_> = field_cells
        .iter()
        .map(|c| entry("field (reference)", 0, "field", c))
        .collect();
    table.push(("field".into(), "(reference)".into(), field_cells));
    pb.finish_and_clear();
    lap("eval_equal_budget_seconds", &mut t);
    // The equal-budget table is the study's main result: written now, so a run stopped in the
    // curve or the ablations keeps it (the final write replaces it with everything).
    let partial = json!({
        "study": "sampling",
        "complete": false,
        "seed": seed,
        "seconds": t0.elapsed().as_secs_f64(),
        "datasets": datasets,
        "training": train_log,
        "equal_budget": equal,
        "equal_budget_pooled": equal_pooled,
        "references": references,
    });
    vfaug_protocol::episodes::write_atomic(
        &out.join("results.json"),
        serde_json::to_string_pretty(&partial)?.as_bytes(),
    )?;
    plot_equal_budget(&out.join("sampling_equal_budget.png"), &plan, &table)?;

    // The best strategy: the MLP's really-perturbed success at t = 70.
    let t70 = |policy: &str, arm: &str| {
        table
            .iter()
            .find(|(p, a, _)| p == policy && a == arm)
            .and_then(|(_, _, cells)| cells.iter().find(|c| c.trigger == Some(Trigger::Step(70))))
            .map_or(-1.0, |c| {
                crate::util::stats::rate(c.perturbed_successes, c.perturbed)
            })
    };
    // Ties go to the strategy listed first in `Strategy::ALL`.
    let best = Strategy::ALL
        .iter()
        .enumerate()
        .max_by(|(i, a), (j, b)| {
            t70("MLP", a.name())
                .partial_cmp(&t70("MLP", b.name()))
                .unwrap_or(std::cmp::Ordering::Equal)
                .then(j.cmp(i))
        })
        .map_or(Strategy::Around, |(_, s)| *s);
    rep.line(format!(
        "best strategy by MLP success at t = 70 (really perturbed): {}",
        best.name()
    ));

    // 4. Data-efficiency curve (MLP, t = 70): best, around, rnd.
    let mut curve_arms = vec![Arm::Strategy(best)];
    for a in [Arm::Strategy(Strategy::Around), Arm::Rnd] {
        if !curve_arms.contains(&a) {
            curve_arms.push(a);
        }
    }
    let need = plan.curve_max();
    for &arm in &curve_arms {
        let have = recs[arm.name()].len() as u64;
        if have >= need {
            continue;
        }
        let Arm::Strategy(s) = arm else { continue };
        let cfg = arm_config(&base, arm);
        let mut ex = args.pool.executor(&cfg)?;
        let eps = if s == Strategy::OnPolicy {
            let mut have = recs[arm.name()].clone();
            on_policy_log.extend(on_policy_recoveries(
                &cfg,
                ex.as_mut(),
                seed,
                &demos,
                &mut have,
                need,
                plan.round_size,
                &out.join("on-policy-learners"),
                quiet,
            )?);
            have
        } else {
            field_recoveries(&cfg, ex.as_mut(), seed, &demos, need, quiet)?
        };
        recs.insert(s.name(), eps);
    }
    let mut jobs = Vec::new();
    for &arm in &curve_arms {
        for &n in &plan.curve {
            // 0 recoveries is one model for all. (The equal-budget models are equal in
            // transitions, not in recoveries: the curve trains its own.)
            if n == 0 && arm != curve_arms[0] {
                continue;
            }
            let name = if n == 0 { "demos-only" } else { arm.name() };
            jobs.push(Job {
                arm: name.to_string(),
                seed,
                size: n,
                class: PolicyClass::Mlp,
                dir: models.join(format!("{name}-{n}-mlp")),
                data: data_of(&recs, arm.name(), n),
                sha: format!("{} + {n} of seed {seed}", arm.name()),
            });
        }
    }
    train_jobs(&jobs, &plan, quiet, &mut train_log)?;
    drop(jobs);
    let mut curve = Vec::new();
    let mut curve_rows: Vec<(String, Vec<(u64, Cell)>)> = Vec::new();
    let at70 = [Trigger::Step(70)];
    let pb = progress::bar(0, "curve episodes", quiet);
    let mut zero_cell = None;
    for &arm in &curve_arms {
        let mut row = Vec::new();
        for &n in &plan.curve {
            let dir = if n == 0 {
                models.join("demos-only-0-mlp")
            } else {
                models.join(format!("{}-{n}-mlp", arm.name()))
            };
            let cell = if n == 0 && zero_cell.is_some() {
                zero_cell.clone().unwrap_or_default()
            } else {
                let spec = controller_of(&dir.display().to_string())?;
                let c = evaluate_until(
                    &base,
                    exec.as_mut(),
                    seed,
                    &spec,
                    Perturbation::on(at70[0]),
                    plan.single_budget,
                    &pb,
                )?;
                if n == 0 {
                    zero_cell = Some(c.clone());
                }
                c
            };
            curve.push(entry(arm.name(), n, "mlp", &cell));
            row.push((n, cell));
        }
        curve_rows.push((arm.name().to_string(), row));
    }
    pb.finish_and_clear();
    lap("curve_seconds", &mut t);

    // 5. Field ablations on `around` (MLP; t = 70 and the closing trigger).
    let mut abl = Vec::new();
    if !args.no_ablations {
        let list = ablations(args.quick);
        let mut jobs = Vec::new();
        let mut trained = Vec::new();
        for (i, a) in list.iter().enumerate() {
            let mut cfg = base.clone();
            (a.apply)(&mut cfg);
            cfg.validate()?;
            let mut ex = args.pool.executor(&cfg)?;
            let (r, attempted) =
                try_field_recoveries(&cfg, ex.as_mut(), seed, &demos, plan.recoveries, quiet)?;
            if (r.len() as u64) < plan.recoveries {
                // The ablated field is itself the result: no equal-budget policy to train.
                abl.push(report::untrained_ablation(
                    a,
                    r.len(),
                    attempted,
                    plan.recoveries,
                ));
                continue;
            }
            let data: Vec<Episode> = demos.iter().chain(r.iter()).cloned().collect();
            trained.push(a);
            jobs.push(Job {
                arm: format!("around {}={}", a.parameter, a.value),
                seed,
                size: plan.recoveries,
                class: PolicyClass::Mlp,
                dir: models.join(format!("ablation-{i}-mlp")),
                data,
                sha: format!("ablation {} = {} of seed {seed}", a.parameter, a.value),
            });
        }
        train_jobs(&jobs, &plan, quiet, &mut train_log)?;
        let pb = progress::bar(0, "ablation episodes", quiet);
        for (a, j) in trained.iter().zip(&jobs) {
            let spec = controller_of(&j.dir.display().to_string())?;
            for tr in [Trigger::Step(70), Trigger::Closing] {
                let c = evaluate_until(
                    &base,
                    exec.as_mut(),
                    seed,
                    &spec,
                    Perturbation::on(tr),
                    plan.single_budget,
                    &pb,
                )?;
                let mut e = entry("around", plan.recoveries, "mlp", &c);
                e["parameter"] = json!(a.parameter);
                e["value"] = json!(a.value);
                abl.push(e);
            }
        }
        pb.finish_and_clear();
        lap("ablation_seconds", &mut t);
    }
    drop(exec);
    let secs = t0.elapsed().as_secs_f64();

    print_tables(&plan, &table, &curve_rows, &abl, rep);
    rep.line(format!("wall time {:.1} min", secs / 60.0));
    let res = json!({
        "study": "sampling",
        "complete": true,
        "quick": args.quick,
        "seed": seed,
        "seconds": secs,
        "timing": timing,
        "plan": {
            "demos": plan.demos, "recoveries": plan.recoveries,
            "on_policy_round_size": plan.round_size, "curve": plan.curve,
            "budget": {"mlp": plan.mlp_train.json(), "dp": plan.dp_train.json(), "on_policy_learner_epochs": plan.on_policy_epochs},
            "seeds": plan.seeds,
            "min_perturbed_per_seed": {"mlp": plan.mlp_budget.min_perturbed, "dp": plan.dp_budget.min_perturbed, "single_mlp": plan.single_budget.min_perturbed},
            "max_episodes": {"mlp": plan.mlp_budget.max_episodes, "dp": plan.dp_budget.max_episodes},
            "dp": plan.dp.json(),
            "dp_arms": plan.dp_arms.iter().map(|a| a.name()).collect::<Vec<_>>(),
        },
        "best_strategy": best.name(),
        "datasets": datasets,
        "on_policy_rounds": on_policy_log,
        "training": train_log,
        "equal_budget": equal,
        "equal_budget_pooled": equal_pooled,
        "references": references,
        "curve": curve,
        "ablations": abl,
    });
    let text = serde_json::to_string_pretty(&res)?;
    vfaug_protocol::episodes::write_atomic(&out.join("results.json"), text.as_bytes())?;
    plot_equal_budget(&out.join("sampling_equal_budget.png"), &plan, &table)?;
    plot_curve(&out.join("sampling_curve.png"), &curve_rows)?;
    rep.line(format!(
        "wrote {}, sampling_equal_budget.png and sampling_curve.png",
        out.join("results.json").display()
    ));
    Ok(())
}
