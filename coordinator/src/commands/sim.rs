//! `vfaug sim`: scripted grasp episodes on randomized cube poses, and their grasp quality.

use crate::generate::sim::run_episodes;
use crate::util::progress;
use serde_json::json;
use std::time::Instant;

/// Options of `vfaug sim`.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// Number of episodes.
    pub episodes: u64,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// The `vfaug sim` command.
pub fn run(args: &SimOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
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
