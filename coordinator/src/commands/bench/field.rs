//! `vfaug bench field`: the velocity field's evaluation and rollout cost.

use crate::util::progress;
use serde_json::json;
use std::time::Instant;
use vfaug_worker::CubeLiftEnv;

/// Options of `vfaug bench field`.
#[derive(Debug, Clone)]
pub struct BenchFieldOptions {
    /// Demonstrations (each gives one recorded rollout to replay).
    pub demos: u64,
    /// Measurements (the median is reported).
    pub repeats: u32,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// The `vfaug bench field` command: one field evaluation against one control step of physics.
///
/// Records one rollout around each demo (its observations and the palm/finger targets), then
/// alternately times (a) `VelocityField::act` over the recorded observations and (b) the same
/// control steps as bare `PhysicsPipeline::step` calls. Reports the median ratio per call.
pub fn run(
    args: &BenchFieldOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    use vfaug_protocol::Observation;
    use vfaug_worker::demos::generate_demo;
    use vfaug_worker::field::VelocityField;
    use vfaug_worker::rollout::rollout;
    let cfg = &args.run.cfg;
    crate::ensure!(
        args.demos > 0 && args.repeats > 0,
        "--demos and --repeats must be ≥ 1"
    );
    let mut env = CubeLiftEnv::new(&cfg.task);
    let mut cases = Vec::new();
    for id in 0..args.demos {
        let Ok(d) = generate_demo(cfg, &mut env, cfg.run.seed, id, false).result else {
            continue;
        };
        let r = rollout(cfg, &mut env, &d, cfg.run.seed, 0);
        // Record the rollout's physics targets by replaying its actions.
        env.reset(&vfaug_worker::rollout::demo_init(&d));
        let start = r.start;
        vfaug_worker::rollout::replay_to(&mut env, &d, start.demo_step as usize);
        env.teleport_ee(start.ee_pos, start.ee_yaw);
        let snap = env.snapshot();
        let mut targets = Vec::new();
        for a in &r.episode.actions {
            let before = env.palm_pose();
            env.step(&vfaug_protocol::Action::from_array(a));
            targets.push((
                env.substep_poses(before, env.palm_pose()),
                env.opening_target(),
            ));
        }
        let obs: Vec<Observation> = r.episode.obs.iter().map(Observation::from_array).collect();
        cases.push((d, obs, snap, targets, start.demo_step));
    }
    crate::ensure!(!cases.is_empty(), "no demonstration could be planned");
    let pb = progress::bar(args.repeats as u64, "repeats", args.run.quiet);
    let (mut field_ns, mut step_ns, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..args.repeats {
        let (mut calls, mut steps) = (0u64, 0u64);
        let t = Instant::now();
        for (d, obs, _, _, _) in &cases {
            let f = VelocityField::new(d, cfg);
            for o in obs {
                std::hint::black_box(f.act(o));
                calls += 1;
            }
        }
        let per_call = t.elapsed().as_secs_f64() * 1e9 / calls as f64;
        let t = Instant::now();
        for (_, _, snap, targets, _) in &cases {
            env.restore(snap);
            for (poses, opening) in targets {
                env.bare_control_step(poses, *opening);
                steps += 1;
            }
        }
        let per_step = t.elapsed().as_secs_f64() * 1e9 / steps as f64;
        field_ns.push(per_call);
        step_ns.push(per_step);
        ratios.push(per_call / per_step);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let (f_m, s_m, r_m) = (
        crate::util::stats::median(&field_ns),
        crate::util::stats::median(&step_ns),
        crate::util::stats::median(&ratios),
    );
    rep.line(format!(
        "bench field: {} rollouts × {} repeats; field {:.2} µs a call, physics {:.1} µs a control \
         step; field / physics = {:.2} % (median)",
        cases.len(),
        args.repeats,
        f_m / 1e3,
        s_m / 1e3,
        100.0 * r_m
    ));
    rep.json(&json!({
        "bench": "field",
        "field_us_per_call": f_m / 1e3,
        "physics_us_per_control_step": s_m / 1e3,
        "ratio": r_m,
    }));
    Ok(())
}
