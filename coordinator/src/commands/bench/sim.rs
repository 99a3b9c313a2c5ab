//! `vfaug bench sim`: scripted episodes through `CubeLiftEnv` (controller, action clipping, substep
//! interpolation, observations, penetration queries) against a replay of the very same episodes as
//! bare `PhysicsPipeline::step` calls with the recorded palm and finger targets. Both sides are
//! measured alternately, so machine noise hits them alike.

use super::{Recorded, episode_inits, finite, percent, run_env};
use crate::util::progress;
use serde_json::json;
use std::time::Instant;
use vfaug_worker::CubeLiftEnv;

/// Options of `vfaug bench sim`.
#[derive(Debug, Clone)]
pub struct BenchSimOptions {
    /// Episodes per measurement.
    pub episodes: u64,
    /// Measurements of each side (the median is reported).
    pub repeats: u32,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

fn run_bare(env: &mut CubeLiftEnv, recs: &[Recorded]) -> u64 {
    let mut steps = 0;
    for r in recs {
        env.reset(&r.init);
        for (poses, opening) in &r.steps {
            env.bare_control_step(poses, *opening);
            steps += 1;
        }
    }
    steps
}

/// The `vfaug bench sim` command.
pub fn run(args: &BenchSimOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    let cfg = &args.run.cfg;
    crate::ensure!(
        args.episodes > 0 && args.repeats > 0,
        "--episodes and --repeats must be ≥ 1"
    );
    let inits = episode_inits(&cfg.task, args.episodes);
    let mut env = CubeLiftEnv::new(&cfg.task);
    let (_, recs) = run_env(&mut env, &inits, true);
    let pb = progress::bar(args.repeats as u64, "repeats", args.run.quiet);
    let (mut env_rates, mut bare_rates, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let meter = crate::util::cpu::CpuMeter::start();
    for _ in 0..args.repeats {
        let t = Instant::now();
        let (n_env, _) = run_env(&mut env, &inits, false);
        let env_rate = n_env as f64 / t.elapsed().as_secs_f64();
        let t = Instant::now();
        let n_bare = run_bare(&mut env, &recs);
        let bare_rate = n_bare as f64 / t.elapsed().as_secs_f64();
        env_rates.push(env_rate);
        bare_rates.push(bare_rate);
        ratios.push(env_rate / bare_rate);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let steal = meter.steal_share();
    let (env_m, bare_m, ratio_m) = (
        crate::util::stats::median(&env_rates),
        crate::util::stats::median(&bare_rates),
        crate::util::stats::median(&ratios),
    );
    let physics_step_us = 1e6 / (bare_m * cfg.task.substeps as f64);
    rep.line(format!(
        "bench sim: {} episodes × {} repeats; vfaug env {:.0} control steps/s, bare rapier {:.0} \
         control steps/s ({:.1} µs a physics step); ratio {:.3} (median); the hypervisor \
         kept {} of the CPU time asked for",
        args.episodes,
        args.repeats,
        env_m,
        bare_m,
        physics_step_us,
        ratio_m,
        percent(steal)
    ));
    rep.json(&json!({
        "bench": "sim",
        "episodes": args.episodes,
        "repeats": args.repeats,
        "env_control_steps_per_s": env_m,
        "bare_control_steps_per_s": bare_m,
        "physics_step_us": physics_step_us,
        "ratio": ratio_m,
        "steal_share": finite(steal),
    }));
    Ok(())
}
