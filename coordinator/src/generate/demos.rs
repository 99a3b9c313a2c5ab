//! `vfaug demos`: plan demonstrations, execute them in physics, keep the successful ones.

use crate::cli::DemosArgs;
use crate::exec::{ExecStats, Executor, Target};
use crate::{util::output, util::progress};
use anyhow::Context;
use serde_json::json;
use std::time::Instant;
use vfaug_protocol::Config;
use vfaug_protocol::episodes::EpisodeSet;
use vfaug_worker::job::JobKind;

/// Plans and executes demos of the run `seed` in id order on `exec`.
pub fn build_demo_set(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    target: Target,
    random_start: bool,
    mut on_done: impl FnMut(),
) -> anyhow::Result<(EpisodeSet, ExecStats, Vec<f64>)> {
    let mut set = EpisodeSet {
        config_toml: cfg.to_toml_string(),
        seed,
        attempted: 0,
        rejected: Vec::new(),
        episodes: Vec::new(),
    };
    let mut plan_ms = Vec::new();
    let kind = JobKind::Demos { random_start };
    let stats = exec.run(cfg, seed, &kind, target, &mut |r| {
        plan_ms.push(r.plan_ms);
        set.attempted += 1;
        match r.outcome {
            Ok(ep) => set.episodes.push(ep),
            Err(reason) => set.rejected.push((r.id, reason)),
        }
        on_done();
        Ok(())
    })?;
    Ok((set, stats, plan_ms))
}

/// The p-quantile (nearest rank) of a sample.
pub fn quantile(xs: &[f64], p: f64) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let k = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[k - 1]
}

/// The `vfaug demos` command.
pub fn cmd(args: &DemosArgs) -> anyhow::Result<()> {
    let cfg = crate::load_config(args.common.config.as_deref())?;
    anyhow::ensure!(args.count > 0, "--count must be at least 1");
    output::check_writable(&args.out, args.force)?;
    let seed = args.seed.unwrap_or(cfg.run.seed);
    let mut exec = args.pool.executor(&cfg)?;
    let pb = progress::bar(args.count, "demos", args.common.quiet);
    let t0 = Instant::now();
    let (set, stats, plan_ms) = build_demo_set(
        &cfg,
        exec.as_mut(),
        seed,
        Target::Attempts(args.count),
        args.random_start,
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
    let (med, p95) = (quantile(&plan_ms, 0.5), quantile(&plan_ms, 0.95));
    let mode = if args.random_start { "random" } else { "home" };
    println!(
        "{} demos planned ({mode} start, seed {seed}): {ok} succeeded in physics ({:.1} %); \
         planning median {med:.2} ms, p95 {p95:.2} ms; wrote {} in {secs:.1} s",
        args.count,
        100.0 * rate,
        args.out.display()
    );
    for (id, reason) in &set.rejected {
        println!("  not kept: demo {} ({reason:?})", id.demo_id);
    }
    if args.common.json {
        crate::print_json(&json!({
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
            "sha256": output::sha256_hex(&bytes),
            "seconds": secs,
        }))?;
    }
    Ok(())
}
