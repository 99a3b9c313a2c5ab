//! `vfaug stress-policy`: a policy's success over a grid of perturbation time × perturbation
//! size — the cube moved by a given distance from where it stands at step t (and optionally the
//! end effector pushed) — evaluated on the pool, written as results.json and a heat map.
//!
//! Episode i of cell (t, r) draws its initial state and the direction of the move from
//! `Rng(seed, Eval, [t, i])`, so all radii of a step share their episodes' initial states and
//! directions: the rows differ only in the distance.

use crate::Context;
use crate::exec::Target;
use crate::train::eval::{Cell, controller_of};
use crate::util::progress;
use serde_json::json;
use std::path::Path;
use std::time::Instant;
use vfaug_worker::eval::{Perturbation, Trigger};
use vfaug_worker::job::JobKind;

/// Options of `vfaug stress-policy`.
#[derive(Debug, Clone)]
pub struct StressPolicyOptions {
    /// The policy's checkpoint directory (or `scripted`, `field`).
    pub model: String,
    /// Perturbation steps as START:END:STEP (END inclusive), e.g. 0:100:10.
    pub steps: String,
    /// Cube re-placement distances as START:END:COUNT (m, evenly spaced), e.g. 0.02:0.15:5.
    pub radius: String,
    /// Also push the end effector this far (m) in a random direction at the perturbation.
    pub push: f32,
    /// Episodes per cell.
    pub episodes: u64,
    /// The policy's name in the plot's title (default: the checkpoint directory's name).
    pub label: Option<String>,
    /// Output directory (results.json, heatmap.png).
    pub out: std::path::PathBuf,
    /// Worker pool options.
    pub pool: crate::exec::Placement,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// Parses `START:END:STEP` (integers, END inclusive).
pub fn parse_steps(s: &str) -> crate::Result<Vec<u32>> {
    let p: Vec<&str> = s.split(':').collect();
    let bad = || crate::err!("--steps {s}: expected START:END:STEP, e.g. 0:100:10");
    crate::ensure!(p.len() == 3, bad());
    let n = |x: &str| x.trim().parse::<u32>().map_err(|_| bad());
    let (a, b, st) = (n(p[0])?, n(p[1])?, n(p[2])?);
    crate::ensure!(
        st > 0 && a <= b,
        "--steps {s}: needs STEP > 0 and START <= END"
    );
    Ok((a..=b).step_by(st as usize).collect())
}

/// Parses `START:END:COUNT` (metres, COUNT evenly spaced values, both ends included).
pub fn parse_radii(s: &str) -> crate::Result<Vec<f32>> {
    let p: Vec<&str> = s.split(':').collect();
    let bad = || crate::err!("--radius {s}: expected START:END:COUNT, e.g. 0.02:0.15:5");
    crate::ensure!(p.len() == 3, bad());
    let f = |x: &str| x.trim().parse::<f32>().map_err(|_| bad());
    let (a, b) = (f(p[0])?, f(p[1])?);
    let n: usize = p[2].trim().parse().map_err(|_| bad())?;
    crate::ensure!(
        a.is_finite() && b.is_finite() && (0.0..=1.0).contains(&a) && (a..=1.0).contains(&b),
        "--radius {s}: distances must be finite, in [0, 1] m, START <= END"
    );
    crate::ensure_usage!(n >= 1, "--radius {s}: COUNT must be at least 1");
    Ok((0..n)
        .map(|i| {
            if n == 1 {
                a
            } else {
                a + (b - a) * i as f32 / (n - 1) as f32
            }
        })
        .collect())
}

/// The `vfaug stress-policy` command.
pub fn run(
    args: &StressPolicyOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let cfg = &args.run.cfg;
    let steps = parse_steps(&args.steps)?;
    let radii = parse_radii(&args.radius)?;
    crate::ensure_usage!(args.episodes > 0, "--episodes must be at least 1");
    crate::ensure!(
        args.push.is_finite() && (0.0..=1.0).contains(&args.push),
        "--push {}: expected a distance in [0, 1] m",
        args.push
    );
    if let Some(&t) = steps.iter().find(|&&t| t >= cfg.task.horizon) {
        crate::bail!(
            "--steps: step {t} is not below the horizon ({})",
            cfg.task.horizon
        );
    }
    let spec = controller_of(&args.model).context("--model")?;
    let seed = args.run.seed;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut exec = args.pool.executor(cfg)?;
    let t0 = Instant::now();
    let n_cells = (steps.len() * radii.len()) as u64;
    let pb = progress::bar(n_cells * args.episodes, "episodes", args.run.quiet);
    let mut grid: Vec<Vec<Cell>> = Vec::new();
    for &r in &radii {
        let mut row = Vec::new();
        for &t in &steps {
            let kind = JobKind::Eval {
                controller: spec.clone(),
                perturbation: Perturbation {
                    trigger: Trigger::Step(t),
                    cube_distance: Some(r),
                    push: args.push,
                },
            };
            let mut cell = Cell::new(Trigger::Step(t));
            let target = Target::Attempts(args.episodes);
            cell.run(cfg, exec.as_mut(), seed, &kind, target, &pb)?;
            row.push(cell);
        }
        grid.push(row);
    }
    pb.finish_and_clear();
    let workers = exec.workers();
    drop(exec);
    let secs = t0.elapsed().as_secs_f64();

    rep.line(format!(
        "stress-policy {} ({} episodes a cell, push {} m, seed {seed}, {secs:.1} s): success rate",
        args.model, args.episodes, args.push
    ));
    let mut head = format!("{:>9}", "radius\\t");
    for t in &steps {
        head += &format!(" {t:>5}");
    }
    rep.line(head.to_string());
    for (r, row) in radii.iter().zip(&grid) {
        let mut line = format!("{:>8.3}m", r);
        for c in row {
            line += &format!(" {:>5.2}", c.successes as f64 / c.episodes.max(1) as f64);
        }
        rep.line(line.to_string());
    }
    let mut cells = Vec::new();
    for (r, row) in radii.iter().zip(&grid) {
        for c in row {
            let mut j = c.json();
            j["radius"] = json!(r);
            j["push"] = json!(args.push);
            cells.push(j);
        }
    }
    let res = json!({
        "model": args.model,
        "seed": seed,
        "episodes": args.episodes,
        "push": args.push,
        "steps": steps,
        "radii": radii,
        "workers": workers,
        "seconds": secs,
        "cells": cells,
    });
    let text = serde_json::to_string_pretty(&res)?;
    vfaug_protocol::episodes::write_atomic(&args.out.join("results.json"), text.as_bytes())?;
    let title = args.label.clone().unwrap_or_else(|| {
        Path::new(&args.model)
            .file_name()
            .map_or(args.model.clone(), |n| n.to_string_lossy().to_string())
    });
    heat_map(
        &args.out.join("heatmap.png"),
        &title,
        &steps,
        &radii,
        &grid,
        args.episodes,
    )
    .context("drawing the heat map")?;
    rep.line(format!(
        "wrote {} and {}",
        args.out.join("results.json").display(),
        args.out.join("heatmap.png").display()
    ));
    rep.json(&res);
    Ok(())
}

/// Red (0) → yellow → green (1).
fn color_of(v: f64) -> plotters::style::RGBColor {
    let v = v.clamp(0.0, 1.0);
    let (r, g) = if v < 0.5 {
        (220.0, 60.0 + 2.0 * v * 160.0)
    } else {
        (220.0 - (v - 0.5) * 2.0 * 170.0, 220.0)
    };
    plotters::style::RGBColor(r as u8, g as u8, 70)
}

fn heat_map(
    path: &Path,
    title: &str,
    steps: &[u32],
    radii: &[f32],
    grid: &[Vec<Cell>],
    episodes: u64,
) -> crate::Result<()> {
    use plotters::prelude::*;
    crate::util::plot::png(path, (1400, 560), |root| {
        let panels = root.split_evenly((1, 2));
        for (k, panel) in panels.iter().enumerate() {
            let perturbed_only = k == 1;
            let caption = if perturbed_only {
                format!("{title}: success, really-perturbed episodes only")
            } else {
                format!("{title}: success ({episodes} episodes a cell)")
            };
            let mut chart = ChartBuilder::on(panel)
                .caption(caption, ("sans-serif", 20))
                .margin(15)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..steps.len() as f64, 0.0..radii.len() as f64)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_labels(steps.len() * 2 + 1)
                .y_labels(radii.len() * 2 + 1)
                .x_label_formatter(&|x| label_at(*x, steps, |t| t.to_string()))
                .y_label_formatter(&|y| label_at(*y, radii, |r| format!("{r:.3}")))
                .x_desc("perturbation step t")
                .y_desc("cube moved by (m)")
                .label_style(("sans-serif", 14))
                .draw()?;
            for (j, row) in grid.iter().enumerate() {
                for (i, c) in row.iter().enumerate() {
                    let (k, n) = if perturbed_only {
                        (c.perturbed_successes, c.perturbed)
                    } else {
                        (c.successes, c.episodes)
                    };
                    let (x, y) = (i as f64, j as f64);
                    let fill = if n == 0 {
                        RGBColor(200, 200, 200)
                    } else {
                        color_of(k as f64 / n as f64)
                    };
                    chart.draw_series(std::iter::once(Rectangle::new(
                        [(x, y), (x + 1.0, y + 1.0)],
                        fill.filled(),
                    )))?;
                    let text = if n == 0 {
                        "—".to_string()
                    } else {
                        format!("{:.2}", k as f64 / n as f64)
                    };
                    chart.draw_series(std::iter::once(Text::new(
                        text,
                        (x + 0.3, y + 0.6),
                        ("sans-serif", 14),
                    )))?;
                    if perturbed_only && n > 0 {
                        chart.draw_series(std::iter::once(Text::new(
                            format!("n={n}"),
                            (x + 0.3, y + 0.3),
                            ("sans-serif", 11),
                        )))?;
                    }
                }
            }
        }
        Ok(())
    })?;
    Ok(())
}

/// The label of the cell centred at `x` (cells are [i, i + 1)), empty elsewhere.
fn label_at<T: Copy>(x: f64, values: &[T], f: impl Fn(T) -> String) -> String {
    let i = (x - 0.5).round();
    if (x - 0.5 - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < values.len() {
        f(values[i as usize])
    } else {
        String::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_parse_and_bad_ones_are_refused() {
        assert_eq!(parse_steps("0:100:10").expect("ok").len(), 11);
        assert_eq!(parse_steps("30:30:5").expect("ok"), vec![30]);
        let r = parse_radii("0.02:0.15:5").expect("ok");
        assert_eq!(r.len(), 5);
        assert!((r[4] - 0.15).abs() < 1e-6 && (r[0] - 0.02).abs() < 1e-6);
        for bad in ["0:100", "a:b:c", "10:0:5", "0:10:0"] {
            assert!(parse_steps(bad).is_err(), "{bad}");
        }
        for bad in ["0.1:0.05:3", "0:0.1:0", "nan:0.1:2", "0:2:3"] {
            assert!(parse_radii(bad).is_err(), "{bad}");
        }
    }
}
