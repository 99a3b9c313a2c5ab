//! `vfaug plot trajectories`: the paper's Fig. 1 — end-effector paths of demonstrations (blue)
//! and of velocity-field rollouts (red, a dot at each perturbed start), as a top view (x–y) and
//! a side view (x–z).

use plotters::prelude::*;
use vfaug_protocol::episodes::{Episode, Source};

/// Options of `vfaug plot trajectories`.
#[derive(Debug, Clone)]
pub struct PlotTrajectoriesOptions {
    /// Dataset file (from `vfaug generate` or `vfaug augment`).
    pub dataset: std::path::PathBuf,
    /// Output PNG file.
    pub out: std::path::PathBuf,
    /// Demonstrations shown (the first N, with all their rollouts).
    pub demos: usize,
    /// Replace an existing output file.
    pub force: bool,
}

/// The cube's outline at the episode's start: its yawed square seen from above (`axis` 1) or
/// its side (`axis` 2).
fn cube_outline(e: &Episode, axis: usize) -> Vec<(f64, f64)> {
    let o = &e.obs[0];
    let (cx, cy, cz) = (o[6] as f64, o[7] as f64, o[8] as f64);
    let h = cz; // resting on the table: half the edge
    if axis == 2 {
        return vec![
            (cx - h, 0.0),
            (cx + h, 0.0),
            (cx + h, 2.0 * h),
            (cx - h, 2.0 * h),
            (cx - h, 0.0),
        ];
    }
    let yaw = e.init[7] as f64;
    let (s, c) = (yaw.sin(), yaw.cos());
    [
        (-1.0, -1.0),
        (1.0, -1.0),
        (1.0, 1.0),
        (-1.0, 1.0),
        (-1.0, -1.0),
    ]
    .iter()
    .map(|(u, v)| (cx + h * (c * u - s * v), cy + h * (s * u + c * v)))
    .collect()
}

fn path(e: &Episode, a: usize, b: usize) -> Vec<(f64, f64)> {
    e.obs.iter().map(|o| (o[a] as f64, o[b] as f64)).collect()
}

/// The `vfaug plot trajectories` command.
pub fn run(
    args: &PlotTrajectoriesOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let episodes = crate::dataset::mcap::load_episodes(&args.dataset)?;
    crate::util::output::check_writable(&args.out, args.force)?;
    let demo_ids: Vec<u64> = episodes
        .iter()
        .filter(|e| e.id.source != Source::Field)
        .map(|e| e.id.demo_id)
        .take(args.demos)
        .collect();
    crate::ensure!(
        !demo_ids.is_empty(),
        "{} holds no demonstrations to plot",
        args.dataset.display()
    );
    let shown: Vec<&Episode> = episodes
        .iter()
        .filter(|e| demo_ids.contains(&e.id.demo_id))
        .collect();
    let n_field = shown
        .iter()
        .filter(|e| e.id.source == Source::Field)
        .count();
    crate::util::plot::png(&args.out, (1600, 760), |root| {
        let (title, body) = root.split_vertically(50);
        title.titled(
            &format!(
                "End-effector paths: {} demonstrations (blue), {} velocity-field rollouts (red)",
                demo_ids.len(),
                n_field
            ),
            ("sans-serif", 26),
        )?;
        let panels = body.split_evenly((1, 2));
        let views = [
            ("top view", 1usize, "y (m)"),
            ("side view", 2usize, "z (m)"),
        ];
        for (area, (name, axis, label)) in panels.iter().zip(views) {
            let yr = if axis == 1 { -0.25..0.25 } else { 0.0..0.32 };
            let mut chart = ChartBuilder::on(area)
                .caption(name, ("sans-serif", 22))
                .margin(15)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(-0.25..0.25, yr)?;
            chart
                .configure_mesh()
                .light_line_style(WHITE)
                .x_desc("x (m)")
                .y_desc(label)
                .label_style(("sans-serif", 16))
                .draw()?;
            let red = RGBColor(215, 40, 40);
            let blue = RGBColor(30, 80, 200);
            for e in shown.iter().filter(|e| e.id.source == Source::Field) {
                let p = path(e, 0, axis);
                chart.draw_series(LineSeries::new(p.clone(), red.mix(0.55).stroke_width(1)))?;
                if let Some(&s) = p.first() {
                    chart.draw_series(std::iter::once(Circle::new(s, 3, red.filled())))?;
                }
            }
            for e in shown.iter().filter(|e| e.id.source != Source::Field) {
                chart.draw_series(LineSeries::new(path(e, 0, axis), blue.stroke_width(3)))?;
                chart.draw_series(std::iter::once(PathElement::new(
                    cube_outline(e, axis),
                    BLACK.mix(0.45).stroke_width(1),
                )))?;
            }
        }
        Ok(())
    })?;
    rep.line(format!(
        "wrote {} ({} demonstrations, {} rollouts)",
        args.out.display(),
        demo_ids.len(),
        n_field
    ));
    Ok(())
}
