//! `vfaug bench plan`: the trajectory optimizer's planning time on the demonstrations' problems.

use crate::util::progress;
use serde_json::json;
use std::time::Instant;

/// Options of `vfaug bench plan`.
#[derive(Debug, Clone)]
pub struct BenchPlanOptions {
    /// Demonstrations planned per start mode.
    pub count: u64,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// The `vfaug bench plan` command: planning time per demonstration, both start modes.
pub fn run(
    args: &BenchPlanOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    use vfaug_worker::demos::{demo_initial_state, plan_grasp};
    let cfg = &args.run.cfg;
    crate::ensure_usage!(args.count > 0, "--count must be at least 1");
    let pb = progress::bar(2 * args.count, "plans", args.run.quiet);
    let mut report = serde_json::Map::new();
    for random_start in [false, true] {
        let mut ms = Vec::new();
        let mut iters = Vec::new();
        let mut failed = 0;
        for id in 0..args.count {
            let init = demo_initial_state(cfg, cfg.run.seed, id, random_start);
            let start = init.start_waypoint();
            let t = Instant::now();
            let r = plan_grasp(cfg, start, init.cube_xy, init.cube_yaw);
            ms.push(t.elapsed().as_secs_f64() * 1e3);
            match r {
                Ok((s, _)) => iters.push(s.iterations as f64),
                Err(_) => failed += 1,
            }
            pb.inc(1);
        }
        let mode = if random_start { "random" } else { "home" };
        let (med, p95) = (
            crate::util::stats::quantile(&ms, 0.5),
            crate::util::stats::quantile(&ms, 0.95),
        );
        let it = crate::util::stats::median(&iters);
        pb.println(format!(
            "bench plan ({mode} start): {} plans, median {med:.2} ms, p95 {p95:.2} ms, \
             median {it} Gauss-Newton iterations, {failed} infeasible",
            args.count
        ));
        report.insert(
            mode.to_string(),
            json!({"plan_ms_median": med, "plan_ms_p95": p95, "iterations_median": it, "infeasible": failed}),
        );
    }
    pb.finish_and_clear();
    rep.json(&serde_json::Value::Object(report));
    Ok(())
}
