//! Shards: one run of `generate` split over machines (or over time, by `vfaug serve`), and the
//! merge that turns the pieces back into the file a single-machine run writes, byte for byte.
//!
//! A dataset is built in *phases*: the demonstrations, then (for "w/ aug") the rollouts around
//! them. Each phase is a numbered sequence of items whose results depend only on (config, seed,
//! item id), and a phase keeps the first `n` successful items in item order (`Target::Kept`).
//! So any contiguous range of items can be computed anywhere, and walking the ranges in item
//! order with the same stopping rule reproduces the single-machine run exactly.
//!
//! A *part* is the outcome of items `start..end` of one phase: an episode file (`.vfe`, SHA-256
//! trailer) with the kept episodes and the rejected ids, plus per-item rollout statistics. A
//! *shard* (`generate --shard-index I --shard-count N`) is a directory with one part per phase
//! and `manifest.json` (config hash, seed, variant, item ranges, counts, sha256 of every file).
//! Every phase but the last is computed in full by every shard, because the last one depends
//! on it (rollouts need all their reference demonstrations; 21,000 of the default run's 48,101
//! transitions, ≈ 45 % of its work: deploy/README.md, "When sharding pays off");
//! the last phase is cut into N contiguous ranges of a planned item count (the target plus a
//! margin for the items that fail). `merge` checks the manifests, walks the parts in order and,
//! should the planned range hold too few successes (a configuration with a low acceptance rate),
//! computes the missing items itself — the result is the same either way.
//!
//! On-policy rounds (`field.strategy = "on-policy"`) are the exception: round r's learner is
//! trained on every round before it, so their items cannot be split. A shard marks that phase
//! `deferred` (no items) and `merge` runs the rounds after the shards' demonstrations, through
//! the same [`walk_on_policy`] that `generate` and `serve` use ([`phases`] is the one plan all
//! of them walk).

pub mod env;
pub mod manifest;
pub mod merge;
pub mod verify;

use crate::Context;
use crate::exec::{ExecStats, Executor, Target};
use crate::generate::part::Part;
use crate::generate::plan::{Variant, phases};
use crate::generate::summary::RunFacts;
use crate::shard::env::Resolved;
use crate::shard::manifest::{MANIFEST, Manifest, PhaseEntry, SHARD_FORMAT_VERSION, slice};
use serde_json::json;
use std::path::Path;
use vfaug_protocol::Config;
use vfaug_protocol::episodes::{Episode, write_atomic};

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

/// Generates one shard into `dir`: every phase but the last in full, the last phase's slice.
#[allow(clippy::too_many_arguments)]
pub fn generate_shard(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    variant: Variant,
    shard: &Resolved,
    dir: &Path,
    force: bool,
    quiet: bool,
) -> crate::Result<(Manifest, ExecStats)> {
    let manifest_path = dir.join(MANIFEST);
    crate::util::output::check_writable(&manifest_path, force)?;
    // Replacing a shard: drop the old manifest first, so the directory never pairs it with
    // new parts (a merge would then see sha256 mismatches instead of an incomplete shard).
    if manifest_path.exists() {
        std::fs::remove_file(&manifest_path)
            .with_context(|| format!("removing {}", manifest_path.display()))?;
    }
    let specs = phases(cfg, variant);
    let mut demos: Vec<Episode> = Vec::new();
    let mut entries = Vec::new();
    let mut es = ExecStats::default();
    let last = specs.len() - 1;
    for (i, spec) in specs.iter().enumerate() {
        let kind = spec.kind(&demos);
        let (target, mode, planned, len) = if i < last {
            (spec.target(), "full", 0, spec.want)
        } else if !spec.sliced() {
            // The merge runs it, after every shard's phases before it (PhaseKind::OnPolicy).
            (Target::Range { start: 0, end: 0 }, "deferred", 0, 0)
        } else {
            let planned = spec.planned_items();
            let (a, b) = slice(planned, shard.spec);
            (Target::Range { start: a, end: b }, "slice", planned, b - a)
        };
        let pb = crate::util::progress::bar(len, spec.name(), quiet);
        let per_item = mode == "slice";
        let (part, st) = if mode == "deferred" {
            (Part::new(cfg, seed, 0), ExecStats::default())
        } else {
            Part::compute(cfg, exec, seed, &kind, target, &mut |ok| {
                if ok || per_item {
                    pb.inc(1)
                }
            })?
        };
        pb.finish_and_clear();
        es.add(&st);
        if i < last {
            crate::ensure!(
                part.set.episodes.len() as u64 == spec.want,
                "only {} of {} {} succeeded in {} attempts",
                part.set.episodes.len(),
                spec.want,
                spec.name(),
                part.set.attempted
            );
            demos = part.set.episodes.clone();
        }
        let file = format!("{}.vfe", spec.name());
        let bytes = part.set.to_bytes();
        write_atomic(&dir.join(&file), &bytes)
            .with_context(|| format!("writing {}", dir.join(&file).display()))?;
        entries.push(PhaseEntry {
            phase: spec.name().into(),
            mode: mode.into(),
            items: [part.start, part.end],
            planned_items: planned,
            kept: part.set.episodes.len() as u64,
            file,
            sha256: crate::util::hash::sha256_hex(&bytes),
            rollout_info: part.info_rows(),
        });
    }
    let toml = cfg.to_toml_string();
    let m = Manifest {
        format: "vfaug-shard".into(),
        version: SHARD_FORMAT_VERSION,
        vfaug_version: env!("CARGO_PKG_VERSION").into(),
        variant: variant.arg().into(),
        seed,
        config_sha256: crate::util::hash::sha256_hex(toml.as_bytes()),
        config_toml: toml,
        shard: shard.spec,
        shard_source: shard.source.clone(),
        phases: entries,
    };
    // The manifest goes last: its presence marks the shard complete.
    let text = serde_json::to_string_pretty(&m).context("encoding the manifest")?;
    write_atomic(&manifest_path, text.as_bytes())
        .with_context(|| format!("writing {}", manifest_path.display()))?;
    Ok((m, es))
}

/// The `vfaug generate` command (the README's main job): unsharded, or one shard of a run.
pub fn generate_cmd(
    args: &GenerateOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    // A signal aborts the run (exit 130, nothing written) up to the dataset's rename, which
    // checks it last; once the dataset is there the summary is written too and the run ends 0.
    // Without a region over the whole command a signal between the rename and the summary
    // killed the process and left a dataset without its summary.
    let _signals = crate::util::signal::Region::enter();
    let cfg = &args.run.cfg;
    let seed = args.run.seed;
    let env = |k: &str| std::env::var(k).ok();
    if let Some(shard) = env::resolve(args.shard_index, args.shard_count, &env)? {
        return generate_shard_cmd(args, cfg, seed, &shard, rep);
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
pub fn generate_shard_cmd(
    args: &GenerateOptions,
    cfg: &Config,
    seed: u64,
    shard: &Resolved,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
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
