//! `vfaug bench render`: the cost of the camera observations against a control step.

use super::{episode_inits, run_env};
use crate::Context;
use crate::util::progress;
use serde_json::json;
use std::time::Instant;
use vfaug_worker::{CubeLiftEnv, ScriptedGrasp, ScriptedParams};

/// Options of `vfaug bench render`.
#[derive(Debug, Clone)]
pub struct BenchRenderOptions {
    /// Scripted episodes whose states are rendered.
    pub episodes: u64,
    /// Measurements (the median is reported).
    pub repeats: u32,
    /// Also write the scene and wrist frames of a grasp as PNG files into this directory.
    pub save_png: Option<std::path::PathBuf>,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// The `vfaug bench render` command: the cost of the camera observations.
///
/// Records the observations of scripted grasp episodes, then times rendering both cameras (RGB,
/// and depth when configured) at the configured size over those states against one control
/// step of the environment. With `--save-png DIR`, writes the scene and wrist frames of the
/// state just after the grasp closes (the frame in docs/).
pub fn run(
    args: &BenchRenderOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    use vfaug_worker::render::{CameraId, render_camera};
    let cfg = &args.run.cfg;
    crate::ensure!(
        args.episodes > 0 && args.repeats > 0,
        "--episodes and --repeats must be ≥ 1"
    );
    let cam = &cfg.dataset.cameras;
    let inits = episode_inits(&cfg.task, args.episodes);
    let mut env = CubeLiftEnv::new(&cfg.task);
    let mut states = Vec::new();
    for init in &inits {
        let mut o = env.reset(init);
        let mut ctrl = ScriptedGrasp::new(ScriptedParams::default());
        while env.step_count() < env.config().horizon && !env.success() {
            states.push(o);
            let a = ctrl.act(&env);
            o = env.step(&a);
        }
    }
    crate::ensure!(!states.is_empty(), "no states recorded");
    let pb = progress::bar(args.repeats as u64, "repeats", args.run.quiet);
    let (mut per_frame_us, mut per_step_ratio) = (Vec::new(), Vec::new());
    let mut checksum = 0u64;
    for _ in 0..args.repeats {
        let t = Instant::now();
        for o in &states {
            for id in CameraId::ALL {
                let f = render_camera(&cfg.task, o, id, cam.width, cam.height, cam.depth);
                checksum = checksum.wrapping_add(f.rgb[f.rgb.len() / 2] as u64);
            }
        }
        let frame_us = t.elapsed().as_secs_f64() * 1e6 / (2 * states.len()) as f64;
        let t = Instant::now();
        let (n, _) = run_env(&mut env, &inits, false);
        let step_us = t.elapsed().as_secs_f64() * 1e6 / n as f64;
        per_frame_us.push(frame_us);
        per_step_ratio.push(2.0 * frame_us / step_us);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let (us, ratio) = (
        crate::util::stats::median(&per_frame_us),
        crate::util::stats::median(&per_step_ratio),
    );
    rep.line(format!(
        "bench render: {}×{} {}, {} states × 2 cameras × {} repeats; {us:.0} µs a frame \
         ({:.0} frames/s), both cameras = {ratio:.2}× a control step of physics (median)",
        cam.width,
        cam.height,
        if cam.depth { "RGB + depth" } else { "RGB" },
        states.len(),
        args.repeats,
        1e6 / us
    ));
    if let Some(dir) = &args.save_png {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        // The first state with the gripper closed on the cube.
        let o = states
            .iter()
            .find(|o| {
                o.gripper_opening < cfg.task.cube.size + 0.002 && o.cube_rel_ee[2].abs() < 0.01
            })
            .unwrap_or(&states[states.len() / 2]);
        for id in CameraId::ALL {
            let f = render_camera(&cfg.task, o, id, cam.width, cam.height, false);
            let png = crate::dataset::export::lerobot::png_rgb(f.width, f.height, &f.rgb)?;
            let p = dir.join(format!("camera_{}.png", id.name()));
            vfaug_protocol::episodes::write_atomic(&p, &png)?;
            rep.line(format!("wrote {}", p.display()));
        }
    }
    rep.json(&json!({
        "bench": "render",
        "width": cam.width,
        "height": cam.height,
        "depth": cam.depth,
        "states": states.len(),
        "repeats": args.repeats,
        "frame_us": us,
        "frames_per_s": 1e6 / us,
        "both_cameras_per_control_step": ratio,
        "checksum": checksum,
    }));
    Ok(())
}
