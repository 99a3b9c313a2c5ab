//! `vfaug reproduce`: the paper's Table I. Builds the three datasets, trains each policy class
//! on each, and evaluates them under cube re-placement at fixed steps and event triggers.

use crate::generate::plan::Variant;
use crate::studies::options::{Budget, ReproduceOptions};
use crate::train::eval::{Cell, CellBudget, evaluate_until, record};
use crate::train::{PolicyClass, TrainRequest, run_parallel, train_file, train_threads};
use crate::util::stats::wilson;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;
use vfaug_worker::eval::{Perturbation, Trigger};
use vfaug_worker::job::EvalSpec;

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
pub fn run(
    args: &ReproduceOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let cfg = args.config()?;
    let q = args.quick;
    // Each cell runs until its seeds together hold `min` really perturbed episodes (MLP 300, DP
    // 100), each seed's model at most `max` episodes; `--episodes N` runs exactly N instead.
    let pooled_min = |class: Option<PolicyClass>| {
        args.min_perturbed.unwrap_or(match (q, class) {
            (true, _) => 5,
            (false, Some(PolicyClass::Dp)) => 100,
            (false, _) => 300,
        })
    };
    let max_per_seed = |class: Option<PolicyClass>| {
        args.max_episodes.unwrap_or(match (q, class) {
            (true, _) => 20,
            (false, Some(PolicyClass::Dp)) => 300,
            (false, _) => 600,
        })
    };
    // Every dataset gets the same optimizer steps (its passes over the data differ); epochs
    // only when asked for explicitly.
    let mlp_budget = Budget::of(
        args.epochs,
        args.steps,
        if q {
            150
        } else {
            PolicyClass::Mlp.default_steps()
        },
    );
    let dp_budget = Budget::of(
        args.dp_epochs,
        args.dp_steps,
        if q {
            40
        } else {
            PolicyClass::Dp.default_steps()
        },
    );
    let n_seeds = args.seeds.unwrap_or(if q { 1 } else { 3 });
    let budget_of = |class: Option<PolicyClass>| {
        let seeds = if class.is_some() { n_seeds } else { 1 };
        match args.episodes {
            Some(n) => CellBudget {
                min_perturbed: u64::MAX,
                max_episodes: n,
            },
            None => CellBudget {
                min_perturbed: pooled_min(class).div_ceil(seeds),
                max_episodes: max_per_seed(class),
            },
        }
    };
    let steps = [0u32, 30, 70];
    // The paper's fixed steps, then the event triggers: a re-placement at the same phase of
    // every episode, whatever the policy's speed.
    let triggers: Vec<Trigger> = steps
        .iter()
        .map(|&t| Trigger::Step(t))
        .chain(Trigger::EVENTS)
        .collect();
    let seed = args.run.seed;
    let t0 = Instant::now();
    let mut exec = args.start(&cfg)?;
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
            args.run.quiet,
            &mut crate::util::report::Discard,
        )?;
        rep.line(format!(
            "dataset {} ({}): {} trajectories, {} transitions",
            variant.name(),
            tag,
            g.built.counts.episodes(),
            g.built.counts.transitions
        ));
        let sha = g.built.counts.sha256.clone();
        datasets.push((variant, tag, path, g.built.counts.transitions, sha));
    }
    // 2. Every model (policy × dataset × training seed), one training per core at once (each is
    //    single-threaded and seeded, so the models do not depend on the schedule); the longest
    //    first. Training seed i is `seed + i`: seed 0 of a run is the run seed, as before.
    let mut jobs = Vec::new();
    for &class in args.policies.iter().rev() {
        for (variant, tag, path, _, sha) in &datasets {
            for i in 0..n_seeds {
                let model = model_dir(&args.out, tag, class, i);
                let b = match class {
                    PolicyClass::Mlp => mlp_budget,
                    PolicyClass::Dp => dp_budget,
                };
                let req = TrainRequest {
                    class,
                    epochs: b.epochs(),
                    steps: b.steps(),
                    seed: seed + i,
                    obs_horizon: None,
                    dp: args.dp,
                    snapshots: Vec::new(),
                    lr: None,
                };
                jobs.push((*variant, path.clone(), sha, model, req));
            }
        }
    }
    // `--reuse-models`: the checkpoints of an earlier run trained exactly so (checked here,
    // before any training starts) are not trained again. Each job's report, reused or trained.
    let mut reports = Vec::new();
    for (_, _, sha, model, req) in &jobs {
        reports.push(if args.reuse_models {
            crate::train::reuse::reused(sha, model, req)?
        } else {
            None
        });
    }
    let threads = train_threads(jobs.len());
    let t_train = Instant::now();
    let todo: Vec<usize> = (0..jobs.len()).filter(|&i| reports[i].is_none()).collect();
    let trained = run_parallel(&todo, |&i, multi| {
        let (_, path, _, model, req) = &jobs[i];
        train_file(path, model, req.clone(), Some(multi), args.run.quiet)
    });
    for (i, r) in todo.into_iter().zip(trained) {
        reports[i] = Some(r?);
    }
    let n_reused = reports.iter().flatten().filter(|r| r.reused).count();
    rep.line(format!(
        "trained {} models in {:.1} min on {threads} threads{}",
        jobs.len() - n_reused,
        t_train.elapsed().as_secs_f64() / 60.0,
        if n_reused > 0 {
            format!(" ({n_reused} reused from {})", args.out.display())
        } else {
            String::new()
        }
    ));
    for ((variant, _, _, _, req), tj) in jobs.iter().zip(reports.into_iter().flatten()) {
        let s = req.seed;
        rep.line(format!(
            "  {} {} seed {s}{}: {}",
            req.class.name(),
            variant.name(),
            if tj.reused { " (reused)" } else { "" },
            tj.line()
        ));
        train_log.push(json!({"dataset": variant.name(), "seed": s, "train": tj.json()}));
    }
    // 3. Evaluation on the pool, in Table I's order, then the reference controllers. Every
    //    seed's model meets the same episodes (the evaluation seed is the run's).
    let mut evals = Vec::new();
    for &class in &args.policies {
        for (variant, tag, _, trans, _) in &datasets {
            let name = class.name();
            for i in 0..n_seeds {
                let model = model_dir(&args.out, tag, class, i);
                let spec = EvalSpec::Model(std::fs::canonicalize(&model)?);
                let row = format!("{} {}", name.to_uppercase(), variant.name());
                let b = budget_of(Some(class));
                evals.push((variant.name(), name, row, spec, Some(seed + i), *trans, b));
            }
        }
    }
    for (name, spec) in [("scripted", EvalSpec::Scripted), ("field", EvalSpec::Field)] {
        let b = budget_of(None);
        evals.push(("reference", name, format!("{name} (ref)"), spec, None, 0, b));
    }
    let mut pooled: Vec<Pooled> = Vec::new();
    let pb = crate::util::progress::bar(
        evals
            .iter()
            .map(|e| e.6.max_episodes.min(e.6.min_perturbed))
            .sum::<u64>()
            * triggers.len() as u64,
        "episodes",
        args.run.quiet,
    );
    for (dataset, policy, row, spec, train_seed, trans, budget) in evals {
        let t_eval = Instant::now();
        let cells = triggers
            .iter()
            .map(|&tr| {
                let pert = Perturbation::on(tr);
                evaluate_until(&cfg, exec.as_mut(), seed, &spec, pert, budget, &pb)
            })
            .collect::<crate::Result<Vec<Cell>>>()?;
        rep.line(format!(
            "  {row}{}: evaluated in {:.1} s",
            train_seed.map_or(String::new(), |s| format!(" seed {s}")),
            t_eval.elapsed().as_secs_f64()
        ));
        let first = results.len();
        record(&mut results, dataset, policy, &cells);
        for j in &mut results[first..] {
            j["seed"] = json!(train_seed);
            j["transitions"] = json!(trans);
        }
        match pooled.iter_mut().find(|p| p.row == row) {
            Some(p) => {
                for (a, b) in p.cells.iter_mut().zip(&cells) {
                    a.merge(b);
                }
                p.seeds.extend(train_seed);
            }
            None => pooled.push(Pooled {
                row,
                dataset,
                policy,
                cells,
                seeds: train_seed.into_iter().collect(),
            }),
        }
    }
    let mut pooled_json = Vec::new();
    for p in pooled {
        let first = pooled_json.len();
        record(&mut pooled_json, p.dataset, p.policy, &p.cells);
        for j in &mut pooled_json[first..] {
            j["seeds"] = json!(p.seeds);
        }
        rows.push((p.row, p.cells));
    }
    pb.finish_and_clear();
    drop(exec);
    let secs = t0.elapsed().as_secs_f64();
    let per_cell = match args.episodes {
        Some(n) => format!("{n} episodes a cell and seed"),
        None => format!(
            "cells run until their seeds hold ≥ {} (MLP) / ≥ {} (DP) really perturbed episodes, ≤ {} / ≤ {} episodes a seed",
            pooled_min(Some(PolicyClass::Mlp)),
            pooled_min(Some(PolicyClass::Dp)),
            max_per_seed(Some(PolicyClass::Mlp)),
            max_per_seed(Some(PolicyClass::Dp))
        ),
    };
    rep.line(format!(
        "\nTable I — success under cube re-placement ({per_cell}; {n_seeds} training seed(s) pooled, 95 % Wilson intervals; paper in parentheses)"
    ));
    let mut head = format!("{:<18}", "");
    for t in &triggers {
        head += &format!(" {:>28}", t.name());
    }
    rep.line(head);
    for (name, cells) in &rows {
        let paper = PAPER.iter().find(|(n, _)| n == name).map(|p| p.1);
        let mut line = format!("{name:<18}");
        for (i, c) in cells.iter().enumerate() {
            let (lo, hi) = wilson(c.successes, c.episodes);
            let r = c.successes as f64 / c.episodes.max(1) as f64;
            let pp = match (paper, i < steps.len()) {
                (Some(p), true) => format!("({:.2})", p[i]),
                _ => "    ".to_string(),
            };
            line += &format!(" {:>28}", format!("{r:.2} [{lo:.2},{hi:.2}] {pp}"));
        }
        rep.line(line.to_string());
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
        rep.line(pl.to_string());
    }
    rep.line(format!("wall time {:.1} min", secs / 60.0));
    let res = json!({
        "seed": seed,
        "quick": args.quick,
        "episodes": args.episodes,
        "cell_budget": {
            "mlp": {"pooled_min_perturbed": pooled_min(Some(PolicyClass::Mlp)), "max_episodes_per_seed": max_per_seed(Some(PolicyClass::Mlp))},
            "dp": {"pooled_min_perturbed": pooled_min(Some(PolicyClass::Dp)), "max_episodes_per_seed": max_per_seed(Some(PolicyClass::Dp))},
            "reference": {"min_perturbed": pooled_min(None), "max_episodes": max_per_seed(None)},
        },
        "budget": {"mlp": mlp_budget.json(), "dp": dp_budget.json()},
        "dp": args.dp.json(),
        "seeds": n_seeds,
        "seconds": secs,
        "training": train_log,
        "cells": results,
        "pooled": pooled_json,
    });
    let text = serde_json::to_string_pretty(&res)?;
    vfaug_protocol::episodes::write_atomic(&args.out.join("results.json"), text.as_bytes())?;
    plot_results(&args.out.join("table1.png"), &rows, &steps)?;
    rep.line(format!(
        "wrote {} and {}",
        args.out.join("results.json").display(),
        args.out.join("table1.png").display()
    ));
    Ok(())
}

fn plot_results(
    path: &std::path::Path,
    rows: &[(String, Vec<Cell>)],
    steps: &[u32],
) -> crate::Result<()> {
    use plotters::prelude::*;
    crate::util::plot::png(path, (1000, 650), |root| {
        let max_t = steps.iter().copied().max().unwrap_or(70) as f64;
        let mut chart = ChartBuilder::on(root)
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
            // The fixed-step cells (the event triggers have no step to plot at).
            let cells: Vec<&Cell> = cells
                .iter()
                .filter(|c| matches!(c.trigger, Some(Trigger::Step(_))))
                .collect();
            let points: Vec<(f64, u64, u64)> = cells
                .iter()
                .map(|c| (c.step as f64, c.successes, c.episodes))
                .collect();
            crate::util::plot::rate_series(&mut chart, name, color, &points)?;
        }
        crate::util::plot::legend(&mut chart, SeriesLabelPosition::MiddleRight, 16)?;
        Ok(())
    })?;
    Ok(())
}

/// Where seed `i`'s model of `class` on dataset `tag` is saved.
fn model_dir(out: &std::path::Path, tag: &str, class: PolicyClass, i: u64) -> PathBuf {
    out.join("models")
        .join(format!("{tag}-{}-s{i}", class.name()))
}

/// A Table I row: one policy on one dataset, its cells pooled over the training seeds.
struct Pooled {
    row: String,
    dataset: &'static str,
    policy: &'static str,
    cells: Vec<Cell>,
    seeds: Vec<u64>,
}
