//! `vfaug demos`: motion-planned demonstrations executed in physics, written as a demo file.

use crate::Context;
use crate::exec::Target;
use crate::generate::demos::build_demo_set;
use crate::{util::output, util::progress};
use serde_json::json;
use std::time::Instant;

/// Options of `vfaug demos`.
#[derive(Debug, Clone)]
pub struct DemosOptions {
    /// Demonstrations to plan (the failed ones are counted and reported, not kept).
    pub count: u64,
    /// Start each demo from a pose uniform in the workspace (the "rnd" baseline).
    pub random_start: bool,
    /// Output file.
    pub out: std::path::PathBuf,
    /// Replace the output file if it exists.
    pub force: bool,
    /// Worker pool options.
    pub pool: crate::exec::Placement,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// The `vfaug demos` command.
pub fn run(args: &DemosOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    let cfg = &args.run.cfg;
    crate::ensure_usage!(args.count > 0, "--count must be at least 1");
    output::check_writable(&args.out, args.force)?;
    let seed = args.run.seed;
    let mut exec = args.pool.executor(cfg)?;
    let pb = progress::bar(args.count, "demos", args.run.quiet);
    let t0 = Instant::now();
    let (set, stats, plan_ms) = build_demo_set(
        cfg,
        exec.as_mut(),
        seed,
        Target::Attempts(args.count),
        args.random_start,
        |_| Ok(()),
        || pb.inc(1),
    )?;
    pb.finish_and_clear();
    drop(exec);
    let bytes = set.to_bytes();
    vfaug_protocol::episodes::write_atomic(&args.out, &bytes)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let secs = t0.elapsed().as_secs_f64();
    let ok = set.episodes.len();
    let rate = ok as f64 / args.count as f64;
    let (med, p95) = (
        crate::util::stats::quantile(&plan_ms, 0.5),
        crate::util::stats::quantile(&plan_ms, 0.95),
    );
    let mode = if args.random_start { "random" } else { "home" };
    rep.line(format!(
        "{} demos planned ({mode} start, seed {seed}): {ok} succeeded in physics ({:.1} %); \
         planning median {med:.2} ms, p95 {p95:.2} ms; wrote {} in {secs:.1} s",
        args.count,
        100.0 * rate,
        args.out.display()
    ));
    for (id, reason) in &set.rejected {
        rep.line(format!("  not kept: demo {} ({reason:?})", id.demo_id));
    }
    rep.json(&json!({
        "planned": args.count,
        "succeeded": ok,
        "success_rate": rate,
        "plan_ms_median": med,
        "plan_ms_p95": p95,
        "failed": set.rejected.iter().map(|(id, r)| json!({"id": id.demo_id, "reason": format!("{r:?}")})).collect::<Vec<_>>(),
        "random_start": args.random_start,
        "seed": seed,
        "workers": stats.workers_started,
        "redispatched": stats.redispatched,
        "out": args.out.display().to_string(),
        "sha256": crate::util::hash::sha256_hex(&bytes),
        "seconds": secs,
    }));
    Ok(())
}
