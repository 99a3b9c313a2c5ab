//! `vfaug generate`, the main job: a dataset from the configuration, unsharded, or one shard of a run
//! (`--shard-index`/`--shard-count`, or the scheduler's environment).

use crate::generate::summary::RunFacts;
use crate::shard::env::Resolved;
use crate::shard::manifest::MANIFEST;
use crate::shard::{env, generate_shard};
use serde_json::json;
use vfaug_protocol::Config;

/// Options of `vfaug generate`.
#[derive(Debug, Clone)]
pub struct GenerateOptions {
    /// Which dataset.
    pub variant: crate::generate::plan::Variant,
    /// Output directory (holds dataset.mcap and summary.json).
    pub out: std::path::PathBuf,
    /// Replace an existing dataset in the output directory.
    pub force: bool,
    /// Generate only this slice (0-based) of `--shard-count` into `--out` (a shard directory
    /// for `vfaug merge`). Default: from the scheduler's environment (SLURM_ARRAY_TASK_ID /
    /// SLURM_ARRAY_TASK_COUNT, or JOB_COMPLETION_INDEX / VFAUG_SHARD_COUNT), else unsharded.
    pub shard_index: Option<u64>,
    /// Number of shards the run is split into.
    pub shard_count: Option<u64>,
    /// Worker pool options.
    pub pool: crate::exec::Placement,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// The `vfaug generate` command (the README's main job): unsharded, or one shard of a run.
pub fn run(args: &GenerateOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    // A signal aborts the run (exit 130, nothing written) up to the dataset's rename, which
    // checks it last; once the dataset is there the summary is written too and the run ends 0.
    // Without a region over the whole command a signal between the rename and the summary
    // killed the process and left a dataset without its summary.
    let _signals = crate::util::signal::Region::enter();
    let cfg = &args.run.cfg;
    let seed = args.run.seed;
    let env = |k: &str| std::env::var(k).ok();
    if let Some(shard) = env::resolve(args.shard_index, args.shard_count, &env)? {
        return run_shard(args, cfg, seed, &shard, rep);
    }
    let data_path = args.out.join("dataset.mcap");
    let new_dirs = crate::util::output::NewDirs::of(&args.out);
    crate::util::output::check_writable(&data_path, args.force)?;
    // Both files are outputs: a summary.json left on its own is not replaced without --force
    // either.
    crate::util::output::check_writable(&args.out.join("summary.json"), args.force)?;
    crate::util::output::check_space(
        &args.out,
        crate::generate::plan::dataset_bytes_upper(cfg, args.variant),
        "the dataset",
    )?;
    let mut exec = args.pool.executor(cfg)?;
    let (workers, active) = (exec.workers(), exec.active_workers());
    let run_prefix = exec.run_prefix();
    let t0 = std::time::Instant::now();
    let meter = crate::util::cpu::CpuMeter::start();
    let g = crate::generate::variant::build_variant(
        cfg,
        exec.as_mut(),
        seed,
        args.variant,
        &data_path,
        args.run.quiet,
        rep,
    )?;
    drop(exec);
    let secs = t0.elapsed().as_secs_f64();
    let steal = Some(meter.steal_share()).filter(|s| s.is_finite());
    let own = meter.own_seconds();
    let c = &g.built.counts;
    let summary = g.built.summary(
        &data_path,
        RunFacts {
            seconds: Some(secs),
            transitions_per_s: Some(c.transitions as f64 / secs.max(1e-9)),
            workers: Some(workers),
            active_workers: (workers > 0).then_some(active),
            workers_started: Some(g.exec.workers_started),
            redispatched: Some(g.exec.redispatched),
            rejected_messages: Some(g.exec.rejected_messages),
            stale_messages: Some(g.exec.stale_messages),
            executor_seconds: Some(g.exec.run_us as f64 / 1e6),
            worker_idle_seconds: (workers > 0).then_some(g.exec.worker_idle_us as f64 / 1e6),
            cpu_steal_share: steal,
            coordinator_cpu_seconds: own,
            run_prefix,
            coordinator_peak_rss_kb: crate::util::output::peak_rss_kb(),
            ..RunFacts::default()
        },
    );
    summary.write(&args.out.join("summary.json"))?;
    new_dirs.keep();
    rep.line(format!(
        "generate ({}): {} trajectories ({} demo, {} field, {} rnd), {} transitions in {secs:.1} s \
         on {} -> {} (sha256 {})",
        args.variant.name(),
        summary.trajectories,
        summary.by_source.demo,
        summary.by_source.field,
        summary.by_source.rnd,
        summary.transitions,
        match (workers, active) {
            (0, _) => "this process".to_string(),
            (w, a) if a < w => format!("{w} workers ({a} at once, one a core; {} spares)", w - a),
            (w, _) => format!("{w} workers"),
        },
        data_path.display(),
        &summary.sha256[..12]
    ));
    rep.json(&summary.json());
    Ok(())
}

/// `vfaug generate --shard-index I --shard-count N` (or from the scheduler's environment).
fn run_shard(
    args: &GenerateOptions,
    cfg: &Config,
    seed: u64,
    shard: &Resolved,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    // Even with --quiet: a scheduler's log says which shard this is and where that came from
    // (a Slurm array, a Kubernetes index, the flags); `one_shard_and_many_shards_…` holds it.
    crate::note!(
        "shard {} of {} (from {})",
        shard.spec.index,
        shard.spec.count,
        shard.source
    );
    let t0 = std::time::Instant::now();
    let mut exec = args.pool.executor(cfg)?;
    let (workers, active) = (exec.workers(), exec.active_workers());
    let (m, es) = generate_shard(
        cfg,
        exec.as_mut(),
        seed,
        args.variant,
        shard,
        &args.out,
        args.force,
        args.run.quiet,
    )?;
    drop(exec);
    let secs = t0.elapsed().as_secs_f64();
    let manifest_sha = crate::util::hash::sha256_file(&args.out.join(MANIFEST))?;
    let phases: Vec<String> = m
        .phases
        .iter()
        .map(|p| {
            format!(
                "{} {} items {}..{} ({} kept)",
                p.phase, p.mode, p.items[0], p.items[1], p.kept
            )
        })
        .collect();
    rep.line(format!(
        "generate ({}) shard {} of {}: {} in {secs:.1} s -> {}",
        args.variant.name(),
        m.shard.index,
        m.shard.count,
        phases.join("; "),
        args.out.display()
    ));
    rep.json(&json!({
        "variant": args.variant.name(),
        "seed": seed,
        "shard_index": m.shard.index,
        "shard_count": m.shard.count,
        "shard_source": m.shard_source,
        "config_sha256": m.config_sha256,
        "phases": m.phases.iter().map(|p| json!({
            "phase": p.phase, "mode": p.mode, "items": p.items, "kept": p.kept,
            "planned_items": p.planned_items, "file": p.file, "sha256": p.sha256,
        })).collect::<Vec<_>>(),
        "manifest": args.out.join(MANIFEST).display().to_string(),
        "manifest_sha256": manifest_sha,
        "workers": workers,
        "active_workers": active,
        "redispatched": es.redispatched,
        "seconds": secs,
    }));
    Ok(())
}
