//! `vfaug sim`: scripted grasp episodes on randomized cube poses, with grasp-quality statistics.

use crate::util::progress;
use serde_json::json;
use std::time::Instant;
use vfaug_protocol::{Domain, Rng, TaskConfig};
use vfaug_worker::math::Fnv;
use vfaug_worker::{CubeLiftEnv, InitialState, ScriptedParams, run_scripted};

/// Options of `vfaug sim`.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// Number of episodes.
    pub episodes: u64,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// What a batch of scripted episodes measured.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSummary {
    /// Episodes run.
    pub episodes: u64,
    /// Episodes that lifted the cube.
    pub successes: u64,
    /// Worst slip during a lift (m).
    pub max_slip: f32,
    /// Worst finger–cube interpenetration (m).
    pub max_penetration: f32,
    /// Control steps run in all.
    pub control_steps: u64,
    /// Hash over every episode's final state hash, in episode order.
    pub run_hash: u64,
    /// Ids of failed episodes.
    pub failed: Vec<u64>,
}

/// Runs `episodes` scripted episodes; episode `i` draws its cube pose from (seed, i) alone.
pub fn run_episodes(
    cfg: &TaskConfig,
    seed: u64,
    episodes: u64,
    mut on_done: impl FnMut(),
) -> SimSummary {
    let mut env = CubeLiftEnv::new(cfg);
    let mut s = SimSummary {
        episodes,
        successes: 0,
        max_slip: 0.0,
        max_penetration: 0.0,
        control_steps: 0,
        run_hash: 0,
        failed: Vec::new(),
    };
    let mut h = Fnv::default();
    for i in 0..episodes {
        let mut rng = Rng::for_item(seed, Domain::Sim, &[i]);
        env.reset(&InitialState::sample_home(cfg, &mut rng));
        let e = run_scripted(&mut env, ScriptedParams::default());
        if e.success {
            s.successes += 1;
        } else {
            s.failed.push(i);
        }
        s.max_slip = s.max_slip.max(e.max_slip);
        s.max_penetration = s.max_penetration.max(e.max_penetration);
        s.control_steps += e.steps as u64;
        h.u32(e.state_hash as u32);
        h.u32((e.state_hash >> 32) as u32);
        on_done();
    }
    s.run_hash = h.0;
    s
}

/// The `vfaug sim` command.
pub fn cmd(args: &SimOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    let cfg = &args.run.cfg;
    crate::ensure_usage!(args.episodes > 0, "--episodes must be at least 1");
    let seed = args.run.seed;
    let pb = progress::bar(args.episodes, "episodes", args.run.quiet);
    let t0 = Instant::now();
    let s = run_episodes(&cfg.task, seed, args.episodes, || pb.inc(1));
    let secs = t0.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let rate = s.successes as f64 / s.episodes as f64;
    let steps_per_s = s.control_steps as f64 / secs.max(1e-9);
    rep.line(format!(
        "{} scripted episodes (seed {seed}): {} succeeded ({:.1} %), worst slip {:.3} mm, \
         worst penetration {:.3} mm, {:.0} control steps/s",
        s.episodes,
        s.successes,
        100.0 * rate,
        s.max_slip * 1e3,
        s.max_penetration * 1e3,
        steps_per_s
    ));
    if !s.failed.is_empty() {
        rep.line(format!("failed episodes: {:?}", s.failed));
    }
    rep.json(&json!({
        "episodes": s.episodes,
        "successes": s.successes,
        "success_rate": rate,
        "max_slip_mm": s.max_slip as f64 * 1e3,
        "max_penetration_mm": s.max_penetration as f64 * 1e3,
        "control_steps_per_s": steps_per_s,
        "control_steps": s.control_steps,
        "seed": seed,
        "state_hash": format!("{:016x}", s.run_hash),
    }));
    Ok(())
}
