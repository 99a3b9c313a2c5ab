//! The sampling study's tables and figures: the equal-budget table, the data-efficiency curve
//! and the ablations, printed and plotted.

use super::plan::Plan;
use crate::Context;
use crate::train::eval::Cell;
use std::path::Path;

pub(crate) fn fmt_cell(c: &Cell) -> String {
    if c.perturbed == 0 {
        return format!("— (0/{})", c.episodes);
    }
    let (lo, hi) = crate::util::stats::wilson(c.perturbed_successes, c.perturbed);
    format!(
        "{:.2} [{lo:.2},{hi:.2}] {}/{}",
        crate::util::stats::rate(c.perturbed_successes, c.perturbed),
        c.perturbed_successes,
        c.perturbed
    )
}

pub(crate) fn print_tables(
    plan: &Plan,
    table: &[(String, String, Vec<Cell>)],
    curve: &[(String, Vec<(u64, Cell)>)],
    abl: &[serde_json::Value],
    rep: &mut dyn crate::util::report::Report,
) {
    rep.line(format!(
        "\nEqual budget ({} demos + {} recoveries, {} training seed(s) pooled): success over \
         really-perturbed episodes [95 % Wilson] successes/perturbed",
        plan.demos, plan.recoveries, plan.seeds
    ));
    let mut head = format!("{:<4} {:<18}", "", "strategy");
    for tr in &plan.triggers {
        head += &format!(" {:>26}", tr.name());
    }
    rep.line(head.to_string());
    for (policy, arm, cells) in table {
        let mut line = format!("{policy:<4} {arm:<18}");
        for c in cells {
            line += &format!(" {:>26}", fmt_cell(c));
        }
        rep.line(line.to_string());
        let mut all = format!("{:<4} {:<18}", "", "  all episodes");
        for c in cells {
            all += &format!(
                " {:>26}",
                format!(
                    "{:.2} {}/{}",
                    crate::util::stats::rate(c.successes, c.episodes),
                    c.successes,
                    c.episodes
                )
            );
        }
        rep.line(all.to_string());
    }
    rep.line("\nData efficiency (MLP, t = 70, really perturbed):".to_string());
    for (arm, row) in curve {
        let mut line = format!("  {arm:<10}");
        for (n, c) in row {
            line += &format!("  {n}: {}", fmt_cell(c));
        }
        rep.line(line.to_string());
    }
    if !abl.is_empty() {
        rep.line("\nField ablations (around, MLP, really perturbed):".to_string());
        for e in abl {
            if e["trained"] == false {
                rep.line(format!(
                    "  {:<12} {:<18} the field recovers {} of {} starts (wanted {}): no policy",
                    e["parameter"].as_str().unwrap_or(""),
                    e["value"].as_str().unwrap_or(""),
                    e["field_kept"],
                    e["field_attempted"],
                    e["recoveries_wanted"],
                ));
                continue;
            }
            rep.line(format!(
                "  {:<12} {:<18} {:<10} {:.2} [{:.2},{:.2}] {}/{}",
                e["parameter"].as_str().unwrap_or(""),
                e["value"].as_str().unwrap_or(""),
                e["trigger"].as_str().unwrap_or(""),
                e["perturbed_success_rate"].as_f64().unwrap_or(f64::NAN),
                e["ci_low"].as_f64().unwrap_or(f64::NAN),
                e["ci_high"].as_f64().unwrap_or(f64::NAN),
                e["perturbed_successes"],
                e["perturbed_episodes"],
            ));
        }
    }
}

pub(crate) fn plot_equal_budget(
    path: &Path,
    plan: &Plan,
    table: &[(String, String, Vec<Cell>)],
) -> crate::Result<()> {
    use plotters::prelude::*;
    let classes: Vec<String> = {
        let mut v: Vec<String> = table.iter().map(|(p, _, _)| p.clone()).collect();
        v.dedup();
        v.retain(|p| p != "field");
        v
    };
    crate::util::plot::png(path, (1300, 420 * classes.len().max(1) as u32), |root| {
        let panels = root.split_evenly((classes.len().max(1), 1));
        let nt = plan.triggers.len();
        for (panel, class) in panels.iter().zip(&classes) {
            let rows: Vec<&(String, String, Vec<Cell>)> = table
                .iter()
                .filter(|(p, _, _)| p == class || p == "field")
                .collect();
            let nr = rows.len().max(1) as f64;
            let mut chart = ChartBuilder::on(panel)
                .caption(
                    format!("{class}: success over really-perturbed episodes (equal budget)"),
                    ("sans-serif", 22),
                )
                .margin(15)
                .x_label_area_size(40)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0..nt as f64, 0.0..1.05)?;
            let names: Vec<String> = plan.triggers.iter().map(|t| t.name()).collect();
            chart
                .configure_mesh()
                .x_labels(nt * 2 + 1)
                .x_label_formatter(&|x| {
                    let i = (*x - 0.5).round();
                    if (x - 0.5 - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
                        names[i as usize].clone()
                    } else {
                        String::new()
                    }
                })
                .y_desc("success rate")
                .light_line_style(WHITE)
                .label_style(("sans-serif", 15))
                .draw()?;
            for (k, (policy, arm, cells)) in rows.iter().enumerate() {
                let color = Palette99::pick(k).to_rgba();
                let label = if policy == "field" {
                    "field (reference)".to_string()
                } else {
                    arm.clone()
                };
                let w = 0.8 / nr;
                for (i, c) in cells.iter().enumerate() {
                    if c.perturbed == 0 {
                        continue;
                    }
                    let x0 = i as f64 + 0.1 + k as f64 * w;
                    let r = crate::util::stats::rate(c.perturbed_successes, c.perturbed);
                    chart.draw_series(std::iter::once(Rectangle::new(
                        [(x0, 0.0), (x0 + w * 0.9, r)],
                        color.filled(),
                    )))?;
                    let (lo, hi) = crate::util::stats::wilson(c.perturbed_successes, c.perturbed);
                    let xm = x0 + w * 0.45;
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(xm, lo), (xm, hi)],
                        BLACK.stroke_width(1),
                    )))?;
                }
                chart
                    .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                    .label(label)
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 14, y + 5)], color.filled())
                    });
            }
            crate::util::plot::legend(&mut chart, SeriesLabelPosition::UpperRight, 14)?;
        }
        Ok(())
    })?;
    Ok(())
}

pub(crate) fn plot_curve(path: &Path, rows: &[(String, Vec<(u64, Cell)>)]) -> crate::Result<()> {
    use plotters::prelude::*;
    crate::util::plot::png(path, (900, 600), |root| {
        let max_n = rows
            .iter()
            .flat_map(|(_, r)| r.iter().map(|(n, _)| *n))
            .max()
            .unwrap_or(1) as f64;
        let mut chart = ChartBuilder::on(root)
            .caption(
                "MLP success at t = 70 (really perturbed) vs. recovery trajectories",
                ("sans-serif", 22),
            )
            .margin(20)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d(-0.02 * max_n..1.05 * max_n, 0.0..1.05)?;
        chart
            .configure_mesh()
            .x_desc("recovery trajectories added to the demonstrations")
            .y_desc("success rate")
            .light_line_style(WHITE)
            .label_style(("sans-serif", 16))
            .draw()?;
        for (k, (name, row)) in rows.iter().enumerate() {
            let color = Palette99::pick(k).to_rgba();
            let points: Vec<(f64, u64, u64)> = row
                .iter()
                .filter(|(_, c)| c.perturbed > 0)
                .map(|(n, c)| (*n as f64, c.perturbed_successes, c.perturbed))
                .collect();
            crate::util::plot::rate_series(&mut chart, name, color, &points)?;
        }
        crate::util::plot::legend(&mut chart, SeriesLabelPosition::LowerRight, 16)?;
        Ok(())
    })?;
    Ok(())
}

/// The entry of an ablation whose field cannot label the budget's `wanted` recoveries (it kept
/// `kept` of `attempted` starts), announced on stderr.
pub(crate) fn untrained_ablation(
    a: &super::plan::Ablation,
    kept: usize,
    attempted: u64,
    wanted: u64,
) -> serde_json::Value {
    crate::note!(
        "ablation {} = {}: the field recovers {kept} of {attempted} starts, short of {wanted}; \
         no policy trained",
        a.parameter,
        a.value
    );
    serde_json::json!({
        "strategy": "around", "policy": "mlp", "parameter": a.parameter,
        "value": a.value, "trained": false, "field_kept": kept,
        "field_attempted": attempted, "recoveries_wanted": wanted,
    })
}

/// Writes demos + recoveries as an MCAP dataset (for inspection; training reads memory), the
/// camera images (if any) on `render_threads` (`--render-threads`; default every core).
pub(crate) fn write_dataset(
    cfg: &vfaug_protocol::Config,
    seed: u64,
    path: &Path,
    eps: &[&vfaug_protocol::episodes::Episode],
    render_threads: Option<usize>,
) -> crate::Result<String> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let mut w = crate::dataset::mcap::DatasetWriter::for_run(path, cfg, seed)?;
    // Written after the arm's episodes are made: by default every core renders its images, as
    // in `merge`.
    w.set_render_threads(render_threads.unwrap_or_else(crate::util::cpu::cores));
    for e in eps {
        w.write(e)?;
    }
    w.finish()?;
    crate::util::hash::sha256_file(path)
}
