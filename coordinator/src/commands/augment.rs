//! `vfaug augment`: velocity-field rollouts around the demonstrations of a demo file, streamed
//! into a dataset.

use crate::dataset::mcap::DatasetWriter;
use crate::exec::Target;
use crate::generate::rollouts::stream_rollouts;
use crate::util::{output, progress};
use serde_json::json;
use std::time::Instant;
use vfaug_protocol::episodes::EpisodeSet;

/// Options of `vfaug augment`.
#[derive(Debug)]
pub struct AugmentOptions {
    /// Demonstration file written by `vfaug demos` (its path, for messages).
    pub demos: std::path::PathBuf,
    /// Its demonstrations, read by the resolve step (which also took the run's configuration
    /// and seed from it unless `--config` and `--seed` override them).
    pub demo_set: EpisodeSet,
    /// Rollouts attempted around each demonstration (failed ones are counted, not kept).
    pub per_demo: Option<u32>,
    /// Rollouts to keep in all, attempted in canonical order (demo i mod n, k = i / n).
    pub total: Option<u64>,
    /// Output dataset file (demonstrations + kept rollouts).
    pub out: std::path::PathBuf,
    /// Replace the output file if it exists.
    pub force: bool,
    /// Worker pool options.
    pub pool: crate::exec::Placement,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// The `vfaug augment` command.
pub fn run(args: &AugmentOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    let (demos, cfg, seed) = (&args.demo_set, &args.run.cfg, args.run.seed);
    output::check_writable(&args.out, args.force)?;
    crate::ensure!(
        !demos.episodes.is_empty(),
        "{} holds no demonstrations",
        args.demos.display()
    );
    let n = demos.episodes.len() as u64;
    let target = match (args.per_demo, args.total) {
        // Items are k-major (k = i / n), so the first n·K items are k = 0..K around every demo.
        (Some(k), None) => Target::Attempts(k as u64 * n),
        (None, Some(m)) => Target::Kept {
            n: m,
            limit: crate::generate::plan::rollout_limit(m),
        },
        _ => crate::bail_usage!("give exactly one of --per-demo K or --total M"),
    };
    let mut exec = args.pool.executor(cfg)?;
    let len = match target {
        Target::Kept { n, .. } => n,
        t => t.max_items(),
    };
    let pb = progress::bar(len, "rollouts", args.run.quiet);
    let t0 = Instant::now();
    let mut w = DatasetWriter::for_run(&args.out, cfg, seed)?;
    w.use_executor(exec.as_ref())?;
    let per_attempt = matches!(target, Target::Attempts(_));
    let (stats, es) = stream_rollouts(
        cfg,
        exec.as_mut(),
        &demos.episodes,
        &demos.episodes,
        seed,
        target,
        &mut w,
        |ok| {
            if ok || per_attempt {
                pb.inc(1)
            }
        },
    )?;
    pb.finish_and_clear();
    drop(exec);
    let counts = w.finish()?;
    let secs = t0.elapsed().as_secs_f64();
    let sha = counts.sha256.clone();
    let report = stats.report();
    rep.line(report.line().to_string());
    let mut j = serde_json::to_value(&report)?;
    rep.line(format!(
        "wrote {} ({} trajectories, {} transitions) in {secs:.1} s",
        args.out.display(),
        counts.episodes(),
        counts.transitions
    ));
    j["trajectories"] = json!(counts.episodes());
    j["transitions"] = json!(counts.transitions);
    j["seconds"] = json!(secs);
    j["workers"] = json!(es.workers_started);
    j["redispatched"] = json!(es.redispatched);
    j["sha256"] = json!(sha);
    j["out"] = json!(args.out.display().to_string());
    rep.json(&j);
    Ok(())
}
