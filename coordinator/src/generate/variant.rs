//! `vfaug augment` and `vfaug generate`: velocity-field rollouts around demonstrations, and the
//! paper's three datasets ("w/o aug", "w/ aug", "rnd"), streamed into an MCAP file.

use crate::cli::{AugmentArgs, GenerateArgs, Variant};
use crate::dataset::mcap::{DatasetCounts, DatasetWriter, Provenance};
use crate::exec::{ExecStats, Executor, Target};
use crate::generate::demos::build_demo_set;
use crate::shard::{PhaseKind, PhaseSpec, PhaseWalk};
use crate::{util::output, util::progress};
use anyhow::Context;
use serde_json::json;
use std::path::Path;
use std::time::Instant;
use vfaug_protocol::Config;
use vfaug_protocol::episodes::{Episode, EpisodeSet};
use vfaug_worker::job::{ItemResult, JobKind, RolloutInfo};

/// Acceptance and convergence statistics of a batch of rollouts.
#[derive(Debug, Clone, Default)]
pub struct RolloutStats {
    /// (around attempted, around kept, uniform attempted, uniform kept).
    pub by_kind: [u64; 4],
    /// Distance to the reference at the start and after 10, 20 and 40 steps, per rollout.
    pub distances: Vec<[f32; 4]>,
}

impl RolloutStats {
    /// Counts one rollout result.
    pub fn add(&mut self, r: &ItemResult) {
        if let Some(info) = &r.rollout {
            self.add_info(info, r.outcome.is_ok());
        }
    }

    /// Counts one rollout from its statistics and whether it was kept.
    pub fn add_info(&mut self, info: &RolloutInfo, kept: bool) {
        let base = if info.uniform { 2 } else { 0 };
        self.by_kind[base] += 1;
        self.by_kind[base + 1] += kept as u64;
        self.distances.push(info.distance);
    }

    /// Attempted and kept.
    pub fn totals(&self) -> (u64, u64) {
        (
            self.by_kind[0] + self.by_kind[2],
            self.by_kind[1] + self.by_kind[3],
        )
    }

    /// The acceptance and convergence summary as JSON; printed too when `print`.
    pub fn report(&self, print: bool) -> serde_json::Value {
        let (att, ok) = self.totals();
        let rate = |a: u64, k: u64| {
            if a == 0 {
                f64::NAN
            } else {
                k as f64 / a as f64
            }
        };
        let med = |col: usize| {
            let mut v: Vec<f64> = self.distances.iter().map(|d| d[col] as f64).collect();
            crate::bench::median(&mut v)
        };
        let b = self.by_kind;
        if print {
            println!(
                "rollouts: {ok}/{att} kept ({:.1} %); around τ {}/{}, uniform {}/{}; median distance \
             to τ {:.1} mm at the start, {:.1} after 10 steps, {:.1} after 20, {:.1} after 40",
                100.0 * rate(att, ok),
                b[1],
                b[0],
                b[3],
                b[2],
                1e3 * med(0),
                1e3 * med(1),
                1e3 * med(2),
                1e3 * med(3)
            );
        }
        json!({
            "rollouts_attempted": att,
            "rollouts_kept": ok,
            "acceptance_rate": rate(att, ok),
            "around": {"attempted": b[0], "kept": b[1], "rate": rate(b[0], b[1])},
            "uniform": {"attempted": b[2], "kept": b[3], "rate": rate(b[2], b[3])},
            "distance_median_mm": [1e3 * med(0), 1e3 * med(1), 1e3 * med(2), 1e3 * med(3)],
        })
    }
}

/// Runs rollouts around `demos` on `exec`, writing each kept one to `out` as it arrives.
pub fn stream_rollouts(
    cfg: &Config,
    exec: &mut dyn Executor,
    demos: &[Episode],
    seed: u64,
    target: Target,
    out: &mut DatasetWriter,
    mut on_done: impl FnMut(bool),
) -> anyhow::Result<(RolloutStats, ExecStats)> {
    let mut stats = RolloutStats::default();
    let kind = JobKind::Rollouts {
        demos: demos.to_vec(),
    };
    let exec_stats = exec.run(cfg, seed, &kind, target, &mut |r| {
        stats.add(&r);
        let ok = r.outcome.is_ok();
        if let Ok(ep) = &r.outcome {
            out.write(ep)?;
        }
        on_done(ok);
        Ok(())
    })?;
    Ok((stats, exec_stats))
}

/// SHA-256 of a file, streamed.
pub fn sha256_file(path: &Path) -> anyhow::Result<String> {
    use sha2::{Digest, Sha256};
    let mut f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut h = Sha256::new();
    std::io::copy(&mut f, &mut h).with_context(|| format!("reading {}", path.display()))?;
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// The `vfaug augment` command.
pub fn augment_cmd(args: &AugmentArgs) -> anyhow::Result<()> {
    let demos = EpisodeSet::read(&args.demos).context("reading --demos")?;
    let cfg = match args.common.config.as_deref() {
        Some(p) => Config::load(p)?,
        None => Config::from_toml_str(&demos.config_toml, &args.demos.display().to_string())?,
    };
    output::check_writable(&args.out, args.force)?;
    let seed = args.seed.unwrap_or(demos.seed);
    anyhow::ensure!(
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
            limit: crate::shard::rollout_limit(m),
        },
        _ => anyhow::bail!("give exactly one of --per-demo K or --total M"),
    };
    let mut exec = args.pool.executor(&cfg)?;
    let len = match target {
        Target::Kept { n, .. } => n,
        t => t.max_items(),
    };
    let pb = progress::bar(len, "rollouts", args.common.quiet);
    let t0 = Instant::now();
    let mut w = DatasetWriter::create(
        &args.out,
        Provenance {
            seed,
            config_toml: cfg.to_toml_string(),
        },
        &cfg,
    )?;
    for d in &demos.episodes {
        w.write(d)?;
    }
    let per_attempt = matches!(target, Target::Attempts(_));
    let (stats, es) = stream_rollouts(
        &cfg,
        exec.as_mut(),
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
    let sha = sha256_file(&args.out)?;
    let mut j = stats.report(true);
    println!(
        "wrote {} ({} trajectories, {} transitions) in {secs:.1} s",
        args.out.display(),
        counts.episodes(),
        counts.transitions
    );
    if args.common.json {
        j["trajectories"] = json!(counts.episodes());
        j["transitions"] = json!(counts.transitions);
        j["seconds"] = json!(secs);
        j["workers"] = json!(es.workers_started);
        j["redispatched"] = json!(es.redispatched);
        j["sha256"] = json!(sha);
        j["out"] = json!(args.out.display().to_string());
        crate::print_json(&j)?;
    }
    Ok(())
}

/// What `generate` produced.
#[derive(Debug, Clone)]
pub struct Generated {
    /// Counts written.
    pub counts: DatasetCounts,
    /// JSON summary (without timing).
    pub summary: serde_json::Value,
    /// Executor statistics, summed over the phases.
    pub exec: ExecStats,
}

/// Builds the dataset of a variant on `exec` and streams it into `path`.
pub fn build_variant(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    variant: Variant,
    path: &Path,
    quiet: bool,
    quiet_report: bool,
) -> anyhow::Result<Generated> {
    // The run's plan, the one that shards, merge and serve walk too.
    let plan = crate::shard::phases(cfg, variant);
    let (demo_phase, next) = (plan[0], plan.get(1).copied());
    let PhaseKind::Demos {
        random_start: random,
    } = demo_phase.kind
    else {
        anyhow::bail!("a run starts with its demonstrations");
    };
    let n_demos = demo_phase.want;
    let pb = progress::bar(n_demos, "demos", quiet);
    let (set, mut es, _) =
        build_demo_set(cfg, exec, seed, demo_phase.target(), random, || pb.inc(1))?;
    pb.finish_and_clear();
    let demos_kept = set.episodes.len() as u64;
    anyhow::ensure!(
        demos_kept == n_demos,
        "only {demos_kept} of {n_demos} demonstrations succeeded in {} attempts",
        set.attempted
    );
    if !quiet_report {
        println!(
            "demos: {demos_kept} kept of {} planned ({} start)",
            set.attempted,
            if random { "random" } else { "home" }
        );
    }
    let mut summary = json!({
        "variant": variant.name(),
        "seed": seed,
        "demos_planned": set.attempted,
        "demos_kept": demos_kept,
    });
    let mut w = DatasetWriter::create(
        path,
        Provenance {
            seed,
            config_toml: cfg.to_toml_string(),
        },
        cfg,
    )?;
    for ep in &set.episodes {
        w.write(ep)?;
    }
    if let Some(
        spec @ PhaseSpec {
            kind: PhaseKind::OnPolicy { .. },
            ..
        },
    ) = next
    {
        // DAgger rounds: the learners are intermediate, trained beside the output and removed.
        let mut walk = PhaseWalk::new(spec, true);
        let log = crate::shard::walk_on_policy(
            cfg,
            exec,
            seed,
            &set.episodes,
            &mut walk,
            &mut w,
            &path.with_extension("learners.tmp"),
            quiet,
            &mut |_, round| round(),
        )?;
        walk.finish()?;
        summary["strategy"] = json!("on-policy");
        summary["on_policy_rounds"] = json!(log);
    } else if let Some(spec) = next {
        summary["strategy"] = json!(cfg.field.strategy.name());
        let pb = progress::bar(spec.want, "rollouts", quiet);
        let target = spec.target();
        let (stats, res) = stream_rollouts(cfg, exec, &set.episodes, seed, target, &mut w, |ok| {
            if ok {
                pb.inc(1)
            }
        })?;
        pb.finish_and_clear();
        es.redispatched += res.redispatched;
        es.workers_started = es.workers_started.max(res.workers_started);
        es.rejected_messages += res.rejected_messages;
        es.stale_messages += res.stale_messages;
        let kept = stats.totals().1;
        anyhow::ensure!(
            kept == spec.want,
            "only {kept} of {} rollouts succeeded in {} attempts",
            spec.want,
            stats.totals().0
        );
        summary["rollouts"] = stats.report(!quiet_report);
    }
    let counts = w.finish()?;
    Ok(Generated {
        counts,
        summary,
        exec: es,
    })
}

/// The `vfaug generate` command (the README's main job).
pub fn generate_cmd(args: &GenerateArgs) -> anyhow::Result<()> {
    let cfg = crate::load_config(args.common.config.as_deref())?;
    let seed = args.seed.unwrap_or(cfg.run.seed);
    let env = |k: &str| std::env::var(k).ok();
    if let Some(shard) = crate::shard::resolve(args.shard_index, args.shard_count, &env)? {
        return crate::shard::generate_shard_cmd(args, &cfg, seed, &shard);
    }
    let data_path = args.out.join("dataset.mcap");
    output::check_writable(&data_path, args.force)?;
    // Both files are outputs: a summary.json left on its own is not replaced without --force
    // either.
    output::check_writable(&args.out.join("summary.json"), args.force)?;
    let mut exec = args.pool.executor(&cfg)?;
    let workers = exec.workers();
    let run_prefix = exec.run_prefix();
    let t0 = Instant::now();
    let g = build_variant(
        &cfg,
        exec.as_mut(),
        seed,
        args.variant,
        &data_path,
        args.common.quiet,
        false,
    )?;
    drop(exec);
    let secs = t0.elapsed().as_secs_f64();
    let sha = sha256_file(&data_path)?;
    let c = &g.counts;
    let mut summary = g.summary;
    summary["trajectories"] = json!(c.episodes());
    summary["by_source"] =
        json!({"demo": c.by_source[0], "field": c.by_source[1], "rnd": c.by_source[2]});
    summary["transitions"] = json!(c.transitions);
    summary["seconds"] = json!(secs);
    summary["transitions_per_s"] = json!(c.transitions as f64 / secs.max(1e-9));
    summary["workers"] = json!(workers);
    summary["redispatched"] = json!(g.exec.redispatched);
    summary["rejected_messages"] = json!(g.exec.rejected_messages);
    summary["stale_messages"] = json!(g.exec.stale_messages);
    summary["workers_started"] = json!(g.exec.workers_started);
    if let Some(p) = run_prefix {
        summary["run_prefix"] = json!(p);
    }
    summary["sha256"] = json!(sha);
    summary["dataset"] = json!(data_path.display().to_string());
    if let Some(kb) = crate::util::output::peak_rss_kb() {
        summary["coordinator_peak_rss_kb"] = json!(kb);
    }
    let text = serde_json::to_string_pretty(&summary).context("encoding the summary")?;
    vfaug_protocol::episodes::write_atomic(&args.out.join("summary.json"), text.as_bytes())?;
    println!(
        "generate ({}): {} trajectories ({} demo, {} field, {} rnd), {} transitions in {secs:.1} s \
         on {} -> {} (sha256 {})",
        args.variant.name(),
        c.episodes(),
        c.by_source[0],
        c.by_source[1],
        c.by_source[2],
        c.transitions,
        if workers == 0 {
            "this process".to_string()
        } else {
            format!("{workers} workers")
        },
        data_path.display(),
        &sha[..12]
    );
    if args.common.json {
        crate::print_json(&summary)?;
    }
    Ok(())
}
