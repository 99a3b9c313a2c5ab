//! `vfaug reproduce --study dp-curve`: learning curves of the Diffusion Policy's denoisers, the
//! measurement behind its defaults. Each arm (a denoiser, with or without history jumps) trains
//! once on the "w/ aug" dataset for the DP step budget, saving its EMA weights at fractions of
//! it; every snapshot is evaluated at t = 0 and under the grasp trigger (really perturbed). The
//! last snapshot of each arm is evaluated under every event trigger with the chunk's action
//! horizon 8 and 4: the same weights, re-planning twice as often. The arms train with
//! `--action-horizon`'s value, which only the evaluation reads.

use crate::Context;
use crate::generate::plan::Variant;
use crate::studies::options::{Budget, ReproduceOptions};
use crate::train::eval::{Cell, evaluate, record};
use crate::train::{
    DpChoice, PolicyClass, TrainRequest, run_parallel, snapshot_dir, train_file, train_threads,
};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vfaug_policy::DenoiserKind;
use vfaug_worker::eval::Trigger;
use vfaug_worker::job::EvalSpec;

/// Fractions of the step budget at which the curve is measured.
const POINTS: [f64; 4] = [0.125, 0.25, 0.5, 1.0];

/// The arms: a name and the choice it trains.
fn arms(base: DpChoice) -> Vec<(&'static str, DpChoice)> {
    let unet = DpChoice {
        denoiser: DenoiserKind::Unet,
        history_jump: 0.0,
        ..base
    };
    let resmlp = DpChoice {
        denoiser: DenoiserKind::Resmlp,
        history_jump: 0.0,
        ..base
    };
    let jump = DpChoice {
        history_jump: 0.1,
        ..resmlp
    };
    // The slowest first, so the two cores stay busy.
    vec![("unet", unet), ("resmlp", resmlp), ("resmlp+jump", jump)]
}

/// One arm's measurements.
struct ArmResult {
    name: &'static str,
    choice: DpChoice,
    /// `(step, [t = 0, grasp])` per snapshot.
    points: Vec<(usize, Vec<Cell>)>,
    /// `(action horizon, event-trigger cells)` of the last snapshot.
    horizons: Vec<(usize, Vec<Cell>)>,
    train: serde_json::Value,
    seconds_per_step: f64,
}

/// The `vfaug reproduce --study dp-curve` command.
pub fn run(
    args: &ReproduceOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let cfg = args.config()?;
    let q = args.quick;
    let episodes = args.episodes.unwrap_or(if q { 4 } else { 50 });
    let budget = Budget::of(None, args.dp_steps, if q { 16 } else { 5_000 });
    let total = budget.count();
    let at: Vec<usize> = POINTS
        .iter()
        .map(|f| ((total as f64 * f).round() as usize).max(1))
        .collect();
    let seed = args.run.seed;
    let t0 = Instant::now();
    let mut exec = args.start(&cfg)?;
    let data = args.out.join("datasets").join("w-aug");
    std::fs::create_dir_all(&data)?;
    let path = data.join("dataset.mcap");
    let g = crate::generate::variant::build_variant(
        &cfg,
        exec.as_mut(),
        seed,
        Variant::WAug,
        &path,
        args.run.quiet,
        &mut crate::util::report::Discard,
    )?;
    let transitions = g.built.counts.transitions;
    rep.line(format!(
        "dataset w/ aug: {} trajectories, {transitions} transitions",
        g.built.counts.episodes()
    ));
    let arms = arms(args.dp);
    let models = args.out.join("models");
    let t_train = Instant::now();
    let trained = run_parallel(&arms, |(name, choice), multi| {
        let req = TrainRequest {
            class: PolicyClass::Dp,
            epochs: 1,
            steps: Some(total),
            seed,
            obs_horizon: None,
            dp: *choice,
            snapshots: at.clone(),
            lr: None,
        };
        train_file(&path, &models.join(name), req, Some(multi), args.run.quiet)
    });
    rep.line(format!(
        "trained {} arms × {total} steps in {:.1} min on {} threads",
        arms.len(),
        t_train.elapsed().as_secs_f64() / 60.0,
        train_threads(arms.len())
    ));
    let curve = [Trigger::Step(0), Trigger::Grasp];
    // Every checkpoint meets the same episodes of the run seed.
    let mut cells_of = |dir: &Path, triggers: &[Trigger]| -> crate::Result<Vec<Cell>> {
        let spec = EvalSpec::Model(std::fs::canonicalize(dir)?);
        evaluate(
            &cfg,
            exec.as_mut(),
            seed,
            &spec,
            triggers,
            episodes,
            args.run.quiet,
        )
    };
    let mut results = Vec::new();
    for ((name, choice), r) in arms.iter().zip(trained) {
        let tj = r.with_context(|| format!("training the {name} arm"))?;
        rep.line(format!("  {name}: {}", tj.line()));
        let mut points = Vec::new();
        for &s in &at {
            let cells = cells_of(&snapshot_dir(&models.join(name), s), &curve)?;
            rep.line(format!("    step {s:>6}: {}", fmt_cells(&cells)));
            points.push((s, cells));
        }
        let mut horizons = Vec::new();
        let last = snapshot_dir(&models.join(name), total);
        for h in [8, 4, 1] {
            let dir = if h == choice.action_horizon {
                last.clone()
            } else {
                with_action_horizon(&last, h)?
            };
            let cells = cells_of(&dir, &Trigger::EVENTS)?;
            rep.line(format!("    action horizon {h}: {}", fmt_cells(&cells)));
            horizons.push((h, cells));
        }
        results.push(ArmResult {
            name,
            choice: *choice,
            points,
            horizons,
            seconds_per_step: tj.seconds / tj.steps.max(1) as f64,
            train: tj.json(),
        });
    }
    drop(exec);
    let secs = t0.elapsed().as_secs_f64();
    rep.line(format!("wall time {:.1} min", secs / 60.0));
    let res = json!({
        "study": "dp-curve",
        "seed": seed,
        "quick": q,
        "episodes": episodes,
        "steps": total,
        "snapshots": at,
        "transitions": transitions,
        "seconds": secs,
        "arms": results.iter().map(arm_json).collect::<Vec<_>>(),
    });
    let text = serde_json::to_string_pretty(&res)?;
    vfaug_protocol::episodes::write_atomic(&args.out.join("results.json"), text.as_bytes())?;
    let png = args.out.join("dp_curve.png");
    plot(&png, &results, total)?;
    rep.line(format!(
        "wrote {} and {}",
        args.out.join("results.json").display(),
        png.display()
    ));
    Ok(())
}

/// A copy of the checkpoint in `dir` that executes `h` actions of each chunk.
fn with_action_horizon(dir: &Path, h: usize) -> crate::Result<PathBuf> {
    let out = dir.with_file_name(format!(
        "{}-ah{h}",
        dir.file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default()
    ));
    crate::train::with_action_horizon(dir, h, &out)?;
    Ok(out)
}

fn fmt_cells(cells: &[Cell]) -> String {
    cells
        .iter()
        .map(|c| {
            format!(
                "{} {}/{} (perturbed {}/{})",
                c.trigger.map_or("?".into(), Trigger::name),
                c.successes,
                c.episodes,
                c.perturbed_successes,
                c.perturbed
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn arm_json(a: &ArmResult) -> serde_json::Value {
    let cells = |cells: &[Cell]| {
        let mut v = Vec::new();
        record(&mut v, "w/ aug", "dp", cells);
        v
    };
    json!({
        "arm": a.name,
        "denoiser": a.choice.denoiser.name(),
        "history_jump": a.choice.history_jump,
        "action_horizon": a.choice.action_horizon,
        "seconds_per_step": a.seconds_per_step,
        "train": a.train,
        "points": a.points.iter().map(|(s, c)| json!({"step": s, "cells": cells(c)})).collect::<Vec<_>>(),
        "action_horizons": a.horizons.iter().map(|(h, c)| json!({"action_horizon": h, "cells": cells(c)})).collect::<Vec<_>>(),
    })
}

/// Two panels against optimizer steps: success at t = 0, and really-perturbed success under the
/// grasp trigger.
fn plot(path: &Path, arms: &[ArmResult], total: usize) -> crate::Result<()> {
    use plotters::prelude::*;
    crate::util::plot::png(path, (1400, 600), |root| {
        let panels = root.split_evenly((1, 2));
        let titles = [
            "DP success at t = 0",
            "DP success, re-placed at the grasp (really perturbed)",
        ];
        for (i, (area, title)) in panels.iter().zip(titles).enumerate() {
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 22))
                .margin(20)
                .x_label_area_size(45)
                .y_label_area_size(55)
                .build_cartesian_2d(0.0..total as f64 * 1.05, 0.0..1.05)?;
            chart
                .configure_mesh()
                .x_desc("optimizer steps")
                .y_desc("success rate")
                .light_line_style(WHITE)
                .label_style(("sans-serif", 16))
                .draw()?;
            for (k, a) in arms.iter().enumerate() {
                let color = Palette99::pick(k).to_rgba();
                let points: Vec<(f64, u64, u64)> = a
                    .points
                    .iter()
                    .filter_map(|(s, cells)| {
                        let c = cells.get(i)?;
                        Some(if i == 0 {
                            (*s as f64, c.successes, c.episodes)
                        } else {
                            (*s as f64, c.perturbed_successes, c.perturbed)
                        })
                    })
                    // A cell that never got really perturbed has no rate to draw.
                    .filter(|p| p.2 > 0)
                    .collect();
                let label = format!("{} ({:.2} s/step)", a.name, a.seconds_per_step);
                crate::util::plot::rate_series(&mut chart, &label, color, &points)?;
            }
            crate::util::plot::legend(&mut chart, SeriesLabelPosition::LowerRight, 16)?;
        }
        Ok(())
    })?;
    Ok(())
}
