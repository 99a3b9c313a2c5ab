//! `vfaug augment` and `vfaug generate`: velocity-field rollouts around demonstrations, and the
//! paper's three datasets ("w/o aug", "w/ aug", "rnd").

use crate::cli::{AugmentArgs, GenerateArgs, Variant};
use crate::demos::{DemoCount, build_demo_set};
use crate::{output, progress};
use anyhow::Context;
use serde_json::json;
use std::time::Instant;
use vfaug_protocol::Config;
use vfaug_protocol::episodes::{Episode, EpisodeId, EpisodeSet, FailReason, Source};
use vfaug_worker::CubeLiftEnv;
use vfaug_worker::rollout::{Rollout, StartKind, rollout};

/// How many rollouts to attempt or keep.
#[derive(Debug, Clone, Copy)]
pub enum RolloutCount {
    /// Attempt k = 0..K around every demonstration.
    PerDemo(u32),
    /// Attempt in canonical order (demo i mod n, k = i / n) until `n` are kept, at most `limit`.
    Total {
        /// Rollouts to keep.
        n: u64,
        /// Attempts at most.
        limit: u64,
    },
}

/// Statistics of a batch of rollouts.
#[derive(Debug, Clone, Default)]
pub struct RolloutStats {
    /// Attempted, kept (successful), by start kind: (around attempted, around kept, uniform
    /// attempted, uniform kept).
    pub by_kind: [u64; 4],
    /// Distance to the reference at the start, and after 10, 20 and 40 steps, per rollout.
    pub distances: Vec<[f32; 4]>,
}

impl RolloutStats {
    fn add(&mut self, r: &Rollout) {
        let base = if r.start.kind == StartKind::Around {
            0
        } else {
            2
        };
        self.by_kind[base] += 1;
        self.by_kind[base + 1] += r.episode.success as u64;
        let at = |t: usize| {
            r.distance
                .get(t)
                .or(r.distance.last())
                .copied()
                .unwrap_or(0.0)
        };
        self.distances.push([at(0), at(10), at(20), at(40)]);
    }

    /// Attempted and kept.
    pub fn totals(&self) -> (u64, u64) {
        (
            self.by_kind[0] + self.by_kind[2],
            self.by_kind[1] + self.by_kind[3],
        )
    }
}

/// Runs rollouts around `demos` (in canonical order) and returns (kept, rejected, stats).
pub fn run_rollouts(
    cfg: &Config,
    demos: &[Episode],
    seed: u64,
    count: RolloutCount,
    mut on_done: impl FnMut(bool),
) -> (Vec<Episode>, Vec<(EpisodeId, FailReason)>, RolloutStats) {
    let mut env = CubeLiftEnv::new(&cfg.task);
    let mut kept = Vec::new();
    let mut rejected = Vec::new();
    let mut stats = RolloutStats::default();
    let n = demos.len() as u64;
    if n == 0 {
        return (kept, rejected, stats);
    }
    let mut i = 0u64;
    loop {
        let (demo, k) = match count {
            RolloutCount::PerDemo(kk) => {
                if i >= n * kk as u64 {
                    break;
                }
                // Per demo, all k together: order (demo, k).
                (&demos[(i / kk as u64) as usize], (i % kk as u64) as u32)
            }
            RolloutCount::Total { n: want, limit } => {
                if kept.len() as u64 >= want || i >= limit {
                    break;
                }
                (&demos[(i % n) as usize], (i / n) as u32)
            }
        };
        let r = rollout(cfg, &mut env, demo, seed, k);
        stats.add(&r);
        let ok = r.episode.success;
        if ok {
            kept.push(r.episode);
        } else {
            rejected.push((r.episode.id, FailReason::Execution));
        }
        on_done(ok);
        i += 1;
    }
    // Canonical order in the file: (source, demo id, k).
    kept.sort_by_key(|e| e.id);
    rejected.sort_by_key(|r| r.0);
    (kept, rejected, stats)
}

/// Prints the acceptance and convergence summary of a rollout batch; returns its JSON.
fn report_rollouts(stats: &RolloutStats) -> serde_json::Value {
    let (att, ok) = stats.totals();
    let rate = |a: u64, k: u64| {
        if a == 0 {
            f64::NAN
        } else {
            k as f64 / a as f64
        }
    };
    let med = |col: usize| {
        let mut v: Vec<f64> = stats.distances.iter().map(|d| d[col] as f64).collect();
        crate::bench::median(&mut v)
    };
    let b = stats.by_kind;
    println!(
        "rollouts: {ok}/{att} kept ({:.1} %); around τ {}/{}, uniform {}/{}; median distance to τ \
         {:.1} mm at the start, {:.1} after 10 steps, {:.1} after 20, {:.1} after 40",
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
    json!({
        "rollouts_attempted": att,
        "rollouts_kept": ok,
        "acceptance_rate": rate(att, ok),
        "around": {"attempted": b[0], "kept": b[1], "rate": rate(b[0], b[1])},
        "uniform": {"attempted": b[2], "kept": b[3], "rate": rate(b[2], b[3])},
        "distance_median_mm": [1e3 * med(0), 1e3 * med(1), 1e3 * med(2), 1e3 * med(3)],
    })
}

/// Builds and writes an episode set; returns (sha256 hex, bytes written).
fn write_set(set: &EpisodeSet, path: &std::path::Path) -> anyhow::Result<(String, usize)> {
    let bytes = set.to_bytes();
    vfaug_protocol::episodes::write_atomic(path, &bytes)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok((output::sha256_hex(&bytes), bytes.len()))
}

/// The `vfaug augment` command.
pub fn augment_cmd(args: &AugmentArgs) -> anyhow::Result<()> {
    let demos = EpisodeSet::read(&args.demos)?;
    let cfg = match args.common.config.as_deref() {
        Some(p) => Config::load(p)?,
        None => Config::from_toml_str(&demos.config_toml, &args.demos.display().to_string())?,
    };
    output::check_writable(&args.out, args.force)?;
    let seed = args.seed.unwrap_or(demos.seed);
    let count = match (args.per_demo, args.total) {
        (Some(k), None) => RolloutCount::PerDemo(k),
        (None, Some(n)) => RolloutCount::Total { n, limit: 20 * n },
        _ => anyhow::bail!("give exactly one of --per-demo K or --total M"),
    };
    anyhow::ensure!(
        !demos.episodes.is_empty(),
        "{} holds no demonstrations",
        args.demos.display()
    );
    let len = match count {
        RolloutCount::PerDemo(k) => k as u64 * demos.episodes.len() as u64,
        RolloutCount::Total { n, .. } => n,
    };
    let pb = progress::bar(len, "rollouts", args.common.quiet);
    let t0 = Instant::now();
    let (kept, rejected, stats) = run_rollouts(&cfg, &demos.episodes, seed, count, |ok| {
        if ok || matches!(count, RolloutCount::PerDemo(_)) {
            pb.inc(1)
        }
    });
    pb.finish_and_clear();
    let (att, _) = stats.totals();
    let mut set = demos.clone();
    set.config_toml = cfg.to_toml_string();
    set.attempted += att as u32;
    set.rejected.extend(rejected);
    set.rejected.sort_by_key(|r| r.0);
    set.episodes.extend(kept);
    set.episodes.sort_by_key(|e| e.id);
    let (sha, _) = write_set(&set, &args.out)?;
    let secs = t0.elapsed().as_secs_f64();
    let mut j = report_rollouts(&stats);
    println!(
        "wrote {} ({} trajectories, {} transitions) in {secs:.1} s",
        args.out.display(),
        set.episodes.len(),
        set.transitions()
    );
    if args.common.json {
        j["trajectories"] = json!(set.episodes.len());
        j["transitions"] = json!(set.transitions());
        j["seconds"] = json!(secs);
        j["sha256"] = json!(sha);
        j["out"] = json!(args.out.display().to_string());
        crate::print_json(&j)?;
    }
    Ok(())
}

/// Builds the dataset of a variant from a configuration; returns the set and a JSON summary.
pub fn build_variant(
    cfg: &Config,
    seed: u64,
    variant: Variant,
    quiet: bool,
) -> (EpisodeSet, serde_json::Value) {
    let d = &cfg.dataset;
    let (n_demos, random) = match variant {
        Variant::WoAug | Variant::WAug => (d.demos, false),
        Variant::Rnd => (d.rnd_demos, true),
    };
    let pb = progress::bar(n_demos, "demos", quiet);
    let (mut set, _) = build_demo_set(
        cfg,
        seed,
        DemoCount::Kept {
            n: n_demos,
            limit: 2 * n_demos + 10,
        },
        random,
        || pb.inc(1),
    );
    pb.finish_and_clear();
    let demos_kept = set.episodes.len();
    println!(
        "demos: {demos_kept} kept of {} planned ({} start)",
        set.attempted,
        if random { "random" } else { "home" }
    );
    let mut summary = json!({
        "variant": variant.name(),
        "demos_planned": set.attempted,
        "demos_kept": demos_kept,
    });
    if variant == Variant::WAug {
        let pb = progress::bar(d.rollouts, "rollouts", quiet);
        let demos = set.episodes.clone();
        let (kept, rejected, stats) = run_rollouts(
            cfg,
            &demos,
            seed,
            RolloutCount::Total {
                n: d.rollouts,
                limit: 20 * d.rollouts,
            },
            |ok| {
                if ok {
                    pb.inc(1)
                }
            },
        );
        pb.finish_and_clear();
        let rj = report_rollouts(&stats);
        set.attempted += stats.totals().0 as u32;
        set.rejected.extend(rejected);
        set.episodes.extend(kept);
        summary["rollouts"] = rj;
    }
    set.rejected.sort_by_key(|r| r.0);
    set.episodes.sort_by_key(|e| e.id);
    (set, summary)
}

/// The `vfaug generate` command (the README's main job).
pub fn generate_cmd(args: &GenerateArgs) -> anyhow::Result<()> {
    let cfg = crate::load_config(args.common.config.as_deref())?;
    let seed = args.seed.unwrap_or(cfg.run.seed);
    let data_path = args.out.join("dataset.vfe");
    output::check_writable(&data_path, args.force)?;
    let t0 = Instant::now();
    let (set, mut summary) = build_variant(&cfg, seed, args.variant, args.common.quiet);
    let (sha, size) = write_set(&set, &data_path)?;
    let secs = t0.elapsed().as_secs_f64();
    let count = |s: Source| set.of_source(s).count();
    summary["seed"] = json!(seed);
    summary["trajectories"] = json!(set.episodes.len());
    summary["by_source"] = json!({
        "demo": count(Source::Demo),
        "field": count(Source::Field),
        "rnd": count(Source::Rnd),
    });
    summary["transitions"] = json!(set.transitions());
    summary["seconds"] = json!(secs);
    summary["sha256"] = json!(sha);
    summary["bytes"] = json!(size);
    summary["dataset"] = json!(data_path.display().to_string());
    let text = serde_json::to_string_pretty(&summary).context("encoding the summary")?;
    vfaug_protocol::episodes::write_atomic(&args.out.join("summary.json"), text.as_bytes())?;
    println!(
        "generate ({}): {} trajectories ({} demo, {} field, {} rnd), {} transitions in {secs:.1} s \
         -> {} (sha256 {})",
        args.variant.name(),
        set.episodes.len(),
        count(Source::Demo),
        count(Source::Field),
        count(Source::Rnd),
        set.transitions(),
        data_path.display(),
        &sha[..12]
    );
    if args.common.json {
        crate::print_json(&summary)?;
    }
    Ok(())
}
