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
//! on it (rollouts need all their reference demonstrations; ~30 % of the default run's work);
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

use crate::cli::Variant;
use crate::dataset::mcap::{DatasetWriter, Provenance};
use crate::exec::{ExecStats, Executor, Target};
use crate::generate::sampling::{Round, on_policy_round};
use crate::generate::variant::{Generated, RolloutStats};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::{Path, PathBuf};
use vfaug_protocol::Config;
use vfaug_protocol::episodes::{Episode, EpisodeId, EpisodeSet, write_atomic};
use vfaug_worker::job::{ItemResult, JobKind, RolloutInfo, item_id};

/// Name of a shard's manifest inside its directory.
pub const MANIFEST: &str = "manifest.json";
/// Version of the manifest format (a merge refuses other versions).
pub const SHARD_FORMAT_VERSION: u32 = 1;

/// Which shard of how many.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardSpec {
    /// 0-based index.
    pub index: u64,
    /// Number of shards.
    pub count: u64,
}

/// Where the shard index and count came from (for the log and the manifest).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Resolved {
    /// The shard.
    pub spec: ShardSpec,
    /// A human-readable description of the source, e.g. `--shard-index/--shard-count`.
    pub source: String,
}

fn env_u64(env: &dyn Fn(&str) -> Option<String>, name: &str) -> anyhow::Result<Option<u64>> {
    match env(name) {
        None => Ok(None),
        Some(v) if v.trim().is_empty() => Ok(None),
        Some(v) => v.trim().parse::<u64>().map(Some).map_err(|_| {
            anyhow::anyhow!("{name}={v:?} is not a non-negative integer (a shard index or count)")
        }),
    }
}

/// The shard from the scheduler's environment: a Slurm job array (`SLURM_ARRAY_TASK_ID` minus
/// `SLURM_ARRAY_TASK_MIN`, divided by `SLURM_ARRAY_TASK_STEP`, of `SLURM_ARRAY_TASK_COUNT`) or a
/// Kubernetes Indexed Job (`JOB_COMPLETION_INDEX` of `VFAUG_SHARD_COUNT`).
fn from_env(env: &dyn Fn(&str) -> Option<String>) -> anyhow::Result<Option<Resolved>> {
    let mut found = Vec::new();
    if let Some(id) = env_u64(env, "SLURM_ARRAY_TASK_ID")? {
        let count = env_u64(env, "SLURM_ARRAY_TASK_COUNT")?.context(
            "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not (Slurm sets both for \
             a job array)",
        )?;
        let min = env_u64(env, "SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let step = env_u64(env, "SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
        let max = env_u64(env, "SLURM_ARRAY_TASK_MAX")?;
        anyhow::ensure!(
            id >= min && (id - min) % step == 0,
            "SLURM_ARRAY_TASK_ID={id} is not on the array's grid (min {min}, step {step})"
        );
        if let Some(max) = max {
            anyhow::ensure!(
                (max - min) / step + 1 == count,
                "the job array is not a contiguous range (SLURM_ARRAY_TASK_MIN={min}, MAX={max}, \
                 STEP={step}, COUNT={count}): submit it as --array=0-{}",
                count.saturating_sub(1)
            );
        }
        found.push(Resolved {
            spec: ShardSpec {
                index: (id - min) / step,
                count,
            },
            source: format!(
                "Slurm job array (SLURM_ARRAY_TASK_ID={id}, SLURM_ARRAY_TASK_MIN={min}, \
                 SLURM_ARRAY_TASK_COUNT={count})"
            ),
        });
    }
    if let Some(index) = env_u64(env, "JOB_COMPLETION_INDEX")? {
        let count = env_u64(env, "VFAUG_SHARD_COUNT")?.context(
            "JOB_COMPLETION_INDEX is set (a Kubernetes Indexed Job) but VFAUG_SHARD_COUNT is \
             not: set it to the Job's `completions`",
        )?;
        found.push(Resolved {
            spec: ShardSpec { index, count },
            source: format!(
                "Kubernetes Indexed Job (JOB_COMPLETION_INDEX={index}, VFAUG_SHARD_COUNT={count})"
            ),
        });
    }
    match found.as_slice() {
        [] => Ok(None),
        [one] => Ok(Some(one.clone())),
        [a, b, ..] if a.spec == b.spec => Ok(Some(a.clone())),
        [a, b, ..] => anyhow::bail!(
            "the scheduler environment contradicts itself: {} says shard {} of {}, {} says {} of {}",
            a.source,
            a.spec.index,
            a.spec.count,
            b.source,
            b.spec.index,
            b.spec.count
        ),
    }
}

/// Decides which shard this run is: the `--shard-index/--shard-count` flags if given, else the
/// scheduler's environment (`env`, normally `std::env::var`), else none (an unsharded run).
/// Flags that disagree with a scheduler environment that is also present are an error: that is
/// almost always a script that gives every array task the same index.
pub fn resolve(
    index: Option<u64>,
    count: Option<u64>,
    env: &dyn Fn(&str) -> Option<String>,
) -> anyhow::Result<Option<Resolved>> {
    let from_env = from_env(env)?;
    let flags = match (index, count) {
        (Some(index), Some(count)) => Some(ShardSpec { index, count }),
        (None, None) => None,
        (Some(_), None) => anyhow::bail!("--shard-index needs --shard-count"),
        (None, Some(_)) => anyhow::bail!("--shard-count needs --shard-index"),
    };
    let r = match (flags, from_env) {
        (Some(spec), Some(e)) if e.spec != spec => anyhow::bail!(
            "--shard-index {} --shard-count {} contradicts the {}, which says shard {} of {}",
            spec.index,
            spec.count,
            e.source,
            e.spec.index,
            e.spec.count
        ),
        (Some(spec), _) => Resolved {
            spec,
            source: "--shard-index/--shard-count".into(),
        },
        (None, Some(e)) => e,
        (None, None) => return Ok(None),
    };
    anyhow::ensure!(r.spec.count >= 1, "the shard count must be at least 1");
    anyhow::ensure!(
        r.spec.index < r.spec.count,
        "shard index {} is out of range for {} shards (from {}): indices are 0..{}",
        r.spec.index,
        r.spec.count,
        r.source,
        r.spec.count - 1
    );
    Ok(Some(r))
}

/// What a phase computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PhaseKind {
    /// Planned demonstrations (from random starts for the "rnd" baseline).
    Demos {
        /// Random starts instead of the home pose.
        random_start: bool,
    },
    /// Field rollouts from perturbed states around the demonstrations.
    Rollouts,
    /// DAgger rounds (`field.strategy = "on-policy"`): each round's learner is trained on the
    /// demonstrations and every earlier round, so the rounds run one after the other, never
    /// split between shards: a shard computes the phases before, `merge` runs the rounds.
    OnPolicy {
        /// Items of one round (the last round may be shorter).
        round_size: u64,
    },
}

/// One phase of a variant: which job, and how many of its items are kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PhaseSpec {
    /// What it computes.
    pub kind: PhaseKind,
    /// Successful items kept.
    pub want: u64,
    /// Items attempted at most.
    pub limit: u64,
}

impl PhaseSpec {
    /// The phase's name (in manifests, part files and progress).
    pub fn name(&self) -> &'static str {
        match self.kind {
            PhaseKind::Demos { .. } => "demos",
            PhaseKind::Rollouts => "rollouts",
            PhaseKind::OnPolicy { .. } => "on-policy",
        }
    }

    /// The target `generate` runs this phase with.
    pub fn target(&self) -> Target {
        Target::Kept {
            n: self.want,
            limit: self.limit,
        }
    }

    /// The job of this phase, given the demonstrations kept by the phase before. For on-policy
    /// rounds this is the job's shape only (item ids and outcomes); each round's job, with its
    /// learner, is made by [`crate::generate::sampling::on_policy_round`].
    pub fn kind(&self, demos: &[Episode]) -> JobKind {
        match self.kind {
            PhaseKind::Demos { random_start } => JobKind::Demos { random_start },
            PhaseKind::Rollouts => JobKind::Rollouts {
                demos: demos.to_vec(),
            },
            PhaseKind::OnPolicy { .. } => JobKind::OnPolicy {
                demos: demos.to_vec(),
                model: PathBuf::new(),
                beta: 0.0,
            },
        }
    }

    /// Whether shards split this phase's items (the last phase, unless its items depend on
    /// each other).
    pub fn sliced(&self) -> bool {
        !matches!(self.kind, PhaseKind::OnPolicy { .. })
    }

    /// The items a sharded run splits between its shards: the target plus a margin of 10 %
    /// (and 8) for failed items. The default configuration keeps all 200 demonstrations and
    /// ~99 % of its rollouts (measured: 202 of the 203 items 405..608 of a 3-way split), so the
    /// margin costs ~10 % redundant rollouts and a merge practically never computes items
    /// itself; a configuration with a lower acceptance rate still merges to the same file, with
    /// the merge computing the shortfall.
    pub fn planned_items(&self) -> u64 {
        (self.want + self.want / 10 + 8).min(self.limit)
    }
}

/// Demonstrations attempted at most for `n` kept.
pub fn demo_limit(n: u64) -> u64 {
    2 * n + 10
}

/// Rollouts attempted at most for `n` kept.
pub fn rollout_limit(n: u64) -> u64 {
    20 * n
}

/// The phases of `variant`, in order: the one plan that `generate` (sharded or not), `merge`
/// and `serve` all walk, so the same configuration gives the same dataset on every path.
pub fn phases(cfg: &Config, variant: Variant) -> Vec<PhaseSpec> {
    let d = &cfg.dataset;
    let demos = |n: u64, random_start| PhaseSpec {
        kind: PhaseKind::Demos { random_start },
        want: n,
        limit: demo_limit(n),
    };
    match variant {
        Variant::WoAug => vec![demos(d.demos, false)],
        Variant::Rnd => vec![demos(d.rnd_demos, true)],
        Variant::WAug if cfg.field.strategy == vfaug_protocol::Strategy::OnPolicy => {
            let rounds = cfg.field.on_policy.rounds.max(1) as u64;
            vec![
                demos(d.demos, false),
                PhaseSpec {
                    kind: PhaseKind::OnPolicy {
                        round_size: d.rollouts.div_ceil(rounds).max(1),
                    },
                    // Every on-policy item comes back as an episode (a round fails otherwise).
                    want: d.rollouts,
                    limit: d.rollouts,
                },
            ]
        }
        Variant::WAug => vec![
            demos(d.demos, false),
            PhaseSpec {
                kind: PhaseKind::Rollouts,
                want: d.rollouts,
                limit: rollout_limit(d.rollouts),
            },
        ],
    }
}

/// The outcome of items `start..end` of one phase.
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    /// First item.
    pub start: u64,
    /// One past the last item.
    pub end: u64,
    /// Kept episodes and rejected ids of those items, in item order.
    pub set: EpisodeSet,
    /// For rollouts: one entry per item, in item order (acceptance statistics).
    pub rollout_info: Vec<RolloutInfo>,
}

impl Part {
    /// An empty part starting at `start`, to be filled with [`Part::push`].
    pub fn new(cfg: &Config, seed: u64, start: u64) -> Self {
        Self {
            start,
            end: start,
            set: EpisodeSet {
                config_toml: cfg.to_toml_string(),
                seed,
                attempted: 0,
                rejected: Vec::new(),
                episodes: Vec::new(),
            },
            rollout_info: Vec::new(),
        }
    }

    /// Appends the next item's result.
    pub fn push(&mut self, r: ItemResult) -> anyhow::Result<()> {
        anyhow::ensure!(
            r.index == self.end,
            "item {} arrived where item {} was expected",
            r.index,
            self.end
        );
        self.end += 1;
        self.set.attempted += 1;
        if let Some(info) = r.rollout {
            self.rollout_info.push(info);
        }
        match r.outcome {
            Ok(ep) => self.set.episodes.push(ep),
            Err(reason) => self.set.rejected.push((r.id, reason)),
        }
        Ok(())
    }

    /// Runs the items `target` names (from [`Target::start`]) of `kind` on `exec` into a part.
    pub fn compute(
        cfg: &Config,
        exec: &mut dyn Executor,
        seed: u64,
        kind: &JobKind,
        target: Target,
        on_item: &mut dyn FnMut(bool),
    ) -> anyhow::Result<(Self, ExecStats)> {
        let mut part = Part::new(cfg, seed, target.start());
        let stats = exec.run(cfg, seed, kind, target, &mut |r| {
            on_item(r.outcome.is_ok());
            part.push(r)
        })?;
        Ok((part, stats))
    }

    /// Rollout statistics back from their manifest rows (the inverse of `info_rows`).
    pub(crate) fn info_from_rows(rows: &[[f32; 5]]) -> Vec<RolloutInfo> {
        rows.iter()
            .map(|r| RolloutInfo {
                uniform: r[0] != 0.0,
                distance: [r[1], r[2], r[3], r[4]],
            })
            .collect()
    }

    /// The rollout statistics as `[uniform, d0, d10, d20, d40]` rows (manifest form).
    fn info_rows(&self) -> Vec<[f32; 5]> {
        self.rollout_info
            .iter()
            .map(|i| {
                let d = i.distance;
                [i.uniform as u8 as f32, d[0], d[1], d[2], d[3]]
            })
            .collect()
    }
}

/// A phase's entry in a manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseEntry {
    /// `demos` or `rollouts`.
    pub phase: String,
    /// `full`: computed by every shard up to the point the phase's target is met; `slice`:
    /// this shard's range of the phase's planned items.
    pub mode: String,
    /// The item range `[start, end)` of the part.
    pub items: [u64; 2],
    /// Items split between the shards (`slice` phases).
    pub planned_items: u64,
    /// Kept episodes in the part.
    pub kept: u64,
    /// The part's file, relative to the shard directory.
    pub file: String,
    /// SHA-256 of the part's file.
    pub sha256: String,
    /// Rollouts: `[uniform, d0, d10, d20, d40]` per item (statistics only, not in the dataset).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rollout_info: Vec<[f32; 5]>,
}

/// `manifest.json` of a shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Always `vfaug-shard`.
    pub format: String,
    /// [`SHARD_FORMAT_VERSION`].
    pub version: u32,
    /// The vfaug version that wrote it.
    pub vfaug_version: String,
    /// Dataset variant (`w-aug`, `wo-aug`, `rnd`).
    pub variant: String,
    /// Run seed.
    pub seed: u64,
    /// SHA-256 of `config_toml`.
    pub config_sha256: String,
    /// The configuration, as `generate` normalises it.
    pub config_toml: String,
    /// This shard.
    pub shard: ShardSpec,
    /// Where the index came from.
    pub shard_source: String,
    /// One entry per phase, in order.
    pub phases: Vec<PhaseEntry>,
}

/// The name of a variant on the command line.
pub fn variant_arg(v: Variant) -> &'static str {
    match v {
        Variant::WoAug => "wo-aug",
        Variant::WAug => "w-aug",
        Variant::Rnd => "rnd",
    }
}

/// The variant named `s` on the command line.
pub fn parse_variant(s: &str) -> Option<Variant> {
    [Variant::WoAug, Variant::WAug, Variant::Rnd]
        .into_iter()
        .find(|v| variant_arg(*v) == s)
}

/// The range of `planned` items shard `s` computes: contiguous, every item exactly once.
pub fn slice(planned: u64, s: ShardSpec) -> (u64, u64) {
    let at = |i: u64| ((planned as u128 * i as u128) / s.count as u128) as u64;
    (at(s.index), at(s.index + 1))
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
) -> anyhow::Result<(Manifest, ExecStats)> {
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
        merge_stats(&mut es, &st);
        if i < last {
            anyhow::ensure!(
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
            sha256: crate::util::output::sha256_hex(&bytes),
            rollout_info: part.info_rows(),
        });
    }
    let toml = cfg.to_toml_string();
    let m = Manifest {
        format: "vfaug-shard".into(),
        version: SHARD_FORMAT_VERSION,
        vfaug_version: env!("CARGO_PKG_VERSION").into(),
        variant: variant_arg(variant).into(),
        seed,
        config_sha256: crate::util::output::sha256_hex(toml.as_bytes()),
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

/// Adds `b`'s counters to `a` (workers: the maximum).
pub fn merge_stats(a: &mut ExecStats, b: &ExecStats) {
    a.attempted += b.attempted;
    a.kept += b.kept;
    a.redispatched += b.redispatched;
    a.workers_started = a.workers_started.max(b.workers_started);
    a.rejected_messages += b.rejected_messages;
    a.stale_messages += b.stale_messages;
}

/// A shard directory whose manifest has been read and checked (the parts are read on demand).
#[derive(Debug, Clone)]
pub struct ShardDir {
    /// The directory.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: Manifest,
}

impl ShardDir {
    /// Reads and checks `dir/manifest.json` (format, version, config hash, phases).
    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "{}: no shard manifest ({MANIFEST}); is this the --out directory of a finished \
                 `vfaug generate --shard-index I --shard-count N`?",
                dir.display()
            )
        })?;
        let m: Manifest = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a valid shard manifest", path.display()))?;
        let bad = |what: String| anyhow::anyhow!("{}: {what}", path.display());
        if m.format != "vfaug-shard" || m.version != SHARD_FORMAT_VERSION {
            return Err(bad(format!(
                "format {:?} version {}, this vfaug reads vfaug-shard version \
                 {SHARD_FORMAT_VERSION}",
                m.format, m.version
            )));
        }
        if crate::util::output::sha256_hex(m.config_toml.as_bytes()) != m.config_sha256 {
            return Err(bad("config_sha256 does not match config_toml".into()));
        }
        let variant = parse_variant(&m.variant).ok_or_else(|| {
            bad(format!(
                "unknown variant {:?} (expected w-aug, wo-aug or rnd)",
                m.variant
            ))
        })?;
        if m.shard.count == 0 || m.shard.index >= m.shard.count {
            return Err(bad(format!(
                "shard {} of {} is out of range",
                m.shard.index, m.shard.count
            )));
        }
        let cfg = Config::from_toml_str(&m.config_toml, &path.display().to_string())?;
        let specs = phases(&cfg, variant);
        let names: Vec<&str> = specs.iter().map(|s| s.name()).collect();
        let got: Vec<&str> = m.phases.iter().map(|p| p.phase.as_str()).collect();
        if names != got {
            return Err(bad(format!(
                "phases {got:?}, the variant {} has {names:?}",
                m.variant
            )));
        }
        for (i, (p, spec)) in m.phases.iter().zip(&specs).enumerate() {
            let last = i + 1 == specs.len();
            let [a, b] = p.items;
            let ok = if last && !spec.sliced() {
                p.mode == "deferred" && (a, b) == (0, 0) && p.kept == 0
            } else if last {
                p.mode == "slice"
                    && p.planned_items == spec.planned_items()
                    && (a, b) == slice(p.planned_items, m.shard)
            } else {
                p.mode == "full" && a == 0 && p.kept == spec.want
            };
            if !ok {
                return Err(bad(format!(
                    "phase {} (mode {}, items {a}..{b}, {} kept) is not what shard {} of {} of \
                     this configuration computes",
                    p.phase, p.mode, p.kept, m.shard.index, m.shard.count
                )));
            }
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest: m,
        })
    }

    /// The variant (checked by [`ShardDir::open`]).
    pub fn variant(&self) -> Variant {
        parse_variant(&self.manifest.variant).unwrap_or(Variant::WAug)
    }

    /// The configuration.
    pub fn config(&self) -> anyhow::Result<Config> {
        Ok(Config::from_toml_str(
            &self.manifest.config_toml,
            &self.dir.join(MANIFEST).display().to_string(),
        )?)
    }

    /// Reads phase `i`'s part, checking its sha256 against the manifest, its own checksum, and
    /// that it holds exactly the outcomes of its item range (`kind` gives the items' ids).
    pub fn part(&self, i: usize, kind: &JobKind) -> anyhow::Result<Part> {
        let e = &self.manifest.phases[i];
        let path = self.dir.join(&e.file);
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        let sha = crate::util::output::sha256_hex(&bytes);
        anyhow::ensure!(
            sha == e.sha256,
            "{}: sha256 {}… but the manifest says {}… (the file was changed or damaged)",
            path.display(),
            &sha[..12],
            e.sha256.get(..12).unwrap_or(&e.sha256)
        );
        let set = EpisodeSet::from_bytes(&bytes, &path.display().to_string())?;
        anyhow::ensure!(
            set.config_toml == self.manifest.config_toml && set.seed == self.manifest.seed,
            "{}: configuration or seed differ from the manifest's",
            path.display()
        );
        let part = Part {
            start: e.items[0],
            end: e.items[1],
            set,
            rollout_info: Part::info_from_rows(&e.rollout_info),
        };
        check_part(&part, kind).with_context(|| format!("{}", path.display()))?;
        anyhow::ensure!(
            part.set.episodes.len() as u64 == e.kept,
            "{}: {} kept episodes, the manifest says {}",
            path.display(),
            part.set.episodes.len(),
            e.kept
        );
        Ok(part)
    }
}

/// One item's outcome, in item order.
enum Outcome<'a> {
    Kept(&'a Episode),
    Rejected,
}

/// The outcomes of a part's items in order; fails if the part does not hold exactly one
/// outcome per item of its range, with the ids `kind` gives those items.
fn outcomes<'a>(part: &'a Part, kind: &JobKind) -> anyhow::Result<Vec<Outcome<'a>>> {
    let n = part
        .end
        .checked_sub(part.start)
        .context("range end before start")?;
    anyhow::ensure!(
        part.set.attempted as u64 == n,
        "{} items attempted, the range {}..{} has {n}",
        part.set.attempted,
        part.start,
        part.end
    );
    anyhow::ensure!(
        part.set.episodes.len() + part.set.rejected.len() == n as usize,
        "{} kept + {} rejected outcomes for {n} items",
        part.set.episodes.len(),
        part.set.rejected.len()
    );
    if matches!(kind, JobKind::Rollouts { demos } if demos.is_empty()) {
        anyhow::ensure!(n == 0, "rollout items without demonstrations");
        return Ok(Vec::new());
    }
    let (mut e, mut r) = (0usize, 0usize);
    let mut out = Vec::with_capacity(n as usize);
    for i in part.start..part.end {
        let id: EpisodeId = item_id(kind, i);
        if part.set.episodes.get(e).is_some_and(|ep| ep.id == id) {
            out.push(Outcome::Kept(&part.set.episodes[e]));
            e += 1;
        } else if part.set.rejected.get(r).is_some_and(|(rid, _)| *rid == id) {
            out.push(Outcome::Rejected);
            r += 1;
        } else {
            anyhow::bail!(
                "item {i} ({} {} k {}) has no outcome in the file",
                id.source.name(),
                id.demo_id,
                id.k
            );
        }
    }
    if matches!(kind, JobKind::Rollouts { .. }) {
        anyhow::ensure!(
            part.rollout_info.len() == n as usize,
            "{} rollout statistics for {n} items",
            part.rollout_info.len()
        );
    }
    Ok(out)
}

/// Checks that a part holds exactly the outcomes of its item range.
pub fn check_part(part: &Part, kind: &JobKind) -> anyhow::Result<()> {
    outcomes(part, kind).map(|_| ())
}

/// Walks one phase's items in order with `generate`'s stopping rule.
#[derive(Debug)]
pub struct PhaseWalk {
    spec: PhaseSpec,
    /// Items walked.
    pub attempted: u64,
    /// Kept episodes (only retained for phases a later phase or round depends on).
    pub kept: Vec<Episode>,
    /// Kept items walked.
    pub kept_count: u64,
    /// Rollout statistics of the walked items.
    pub stats: RolloutStats,
    retain: bool,
}

impl PhaseWalk {
    /// Starts walking a phase; `retain` keeps its episodes (for the next phase).
    pub fn new(spec: PhaseSpec, retain: bool) -> Self {
        Self {
            spec,
            attempted: 0,
            kept: Vec::new(),
            kept_count: 0,
            stats: RolloutStats::default(),
            retain,
        }
    }

    /// Whether the phase's target is met.
    pub fn done(&self) -> bool {
        self.spec.target().met(self.attempted, self.kept_count)
    }

    /// The next item the walk needs.
    pub fn next_item(&self) -> u64 {
        self.attempted
    }

    /// Feeds the next part (it must start at [`PhaseWalk::next_item`]), writing kept episodes
    /// to `out` until the target is met.
    pub fn feed(
        &mut self,
        part: &Part,
        kind: &JobKind,
        out: &mut DatasetWriter,
    ) -> anyhow::Result<()> {
        anyhow::ensure!(
            part.start == self.attempted,
            "{}: a part starting at item {} where item {} is next (a gap or an overlap)",
            self.spec.name(),
            part.start,
            self.attempted
        );
        for (j, o) in outcomes(part, kind)?.into_iter().enumerate() {
            if self.done() {
                break;
            }
            self.attempted += 1;
            let ok = matches!(o, Outcome::Kept(_));
            if let Some(info) = part.rollout_info.get(j) {
                self.stats.add_info(info, ok);
            }
            if let Outcome::Kept(ep) = o {
                self.kept_count += 1;
                out.write(ep)?;
                if self.retain {
                    self.kept.push(ep.clone());
                }
            }
        }
        Ok(())
    }

    /// Fails unless the phase kept what it wants (as `generate` does).
    pub fn finish(&self) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.kept_count == self.spec.want,
            "only {} of {} {} succeeded in {} attempts",
            self.kept_count,
            self.spec.want,
            self.spec.name(),
            self.attempted
        );
        Ok(())
    }
}

/// How a walk of on-policy rounds gets one round's part: called with the round's first item
/// and the computation of the round.
pub type RoundUnit<'a> =
    dyn FnMut(u64, &mut dyn FnMut() -> anyhow::Result<Part>) -> anyhow::Result<Part> + 'a;

/// Runs the on-policy rounds `walk` still needs, round by round, writing their episodes to
/// `out`. `unit` gets each round's first item and the computation of that round and returns the
/// round's part (`serve` replays a round it committed before instead of computing it). The
/// learners are intermediate: trained under `workdir`, which is removed at the end, also on
/// failure. Returns the log entries of the rounds computed.
#[allow(clippy::too_many_arguments)]
pub fn walk_on_policy(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    demos: &[Episode],
    walk: &mut PhaseWalk,
    out: &mut DatasetWriter,
    workdir: &Path,
    quiet: bool,
    unit: &mut RoundUnit<'_>,
) -> anyhow::Result<Vec<serde_json::Value>> {
    let PhaseKind::OnPolicy { round_size } = walk.spec.kind else {
        anyhow::bail!("{} is not an on-policy phase", walk.spec.name());
    };
    anyhow::ensure!(
        walk.retain,
        "an on-policy walk keeps its rounds (the learners' data)"
    );
    let _scratch = crate::util::output::RemoveDirOnDrop(workdir.to_path_buf());
    let kind = walk.spec.kind(demos);
    let mut log = Vec::new();
    while !walk.done() {
        let start = walk.next_item();
        let round = Round {
            start,
            end: (start + round_size).min(walk.spec.want),
            size: round_size,
        };
        let part = {
            let have = &walk.kept;
            let mut compute = || {
                let (p, entry) =
                    on_policy_round(cfg, exec, seed, demos, have, round, workdir, quiet)?;
                log.push(entry);
                Ok(p)
            };
            unit(start, &mut compute)?
        };
        walk.feed(&part, &kind, out)?;
    }
    Ok(log)
}

/// Items a merge computes at a time when the shards hold too few successes.
const TOP_UP_CHUNK: u64 = 16;

/// Continues `walk` on `exec` past the parts it was fed until its target is met; returns the
/// items computed.
pub fn top_up(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    kind: &JobKind,
    walk: &mut PhaseWalk,
    out: &mut DatasetWriter,
) -> anyhow::Result<u64> {
    let mut computed = 0;
    while !walk.done() {
        let start = walk.next_item();
        let end = (start + TOP_UP_CHUNK).min(walk.spec.limit);
        let (part, _) = Part::compute(
            cfg,
            exec,
            seed,
            kind,
            Target::Range { start, end },
            &mut |_| {},
        )?;
        computed += end - start;
        walk.feed(&part, kind, out)?;
    }
    Ok(computed)
}

/// The summary a merged (or served) dataset gets: the keys of `generate`'s summary.
pub fn summary(
    variant: Variant,
    seed: u64,
    walks: &[PhaseWalk],
    counts: &crate::dataset::mcap::DatasetCounts,
) -> serde_json::Value {
    let mut s = json!({
        "variant": variant.name(),
        "seed": seed,
        "demos_planned": walks[0].attempted,
        "demos_kept": walks[0].kept_count,
    });
    if let Some(r) = walks.get(1) {
        s["rollouts"] = r.stats.report(false);
    }
    s["trajectories"] = json!(counts.episodes());
    s["by_source"] = json!({"demo": counts.by_source[0], "field": counts.by_source[1],
        "rnd": counts.by_source[2]});
    s["transitions"] = json!(counts.transitions);
    s
}

/// Checks that `shards` are the complete set of one run (same configuration, seed, variant and
/// shard count; every index exactly once) and returns them in index order.
pub fn check_set(mut shards: Vec<ShardDir>) -> anyhow::Result<Vec<ShardDir>> {
    anyhow::ensure!(!shards.is_empty(), "no shard directories given");
    let first = shards[0].clone();
    let m0 = &first.manifest;
    for s in &shards[1..] {
        let m = &s.manifest;
        let what = |k: &str, a: String, b: String| {
            anyhow::anyhow!(
                "{} and {} are shards of different runs: {k} {a} vs {b}; only shards generated \
                 with the same configuration, seed, variant and shard count can be merged",
                first.dir.display(),
                s.dir.display()
            )
        };
        if m.config_sha256 != m0.config_sha256 {
            return Err(what(
                "config sha256",
                format!("{}…", &m0.config_sha256[..12]),
                format!("{}…", m.config_sha256.get(..12).unwrap_or("")),
            ));
        }
        if m.seed != m0.seed {
            return Err(what("seed", m0.seed.to_string(), m.seed.to_string()));
        }
        if m.variant != m0.variant {
            return Err(what("variant", m0.variant.clone(), m.variant.clone()));
        }
        if m.shard.count != m0.shard.count {
            return Err(what(
                "shard count",
                m0.shard.count.to_string(),
                m.shard.count.to_string(),
            ));
        }
        if m.vfaug_version != m0.vfaug_version {
            return Err(what(
                "vfaug version",
                m0.vfaug_version.clone(),
                m.vfaug_version.clone(),
            ));
        }
    }
    let n = m0.shard.count;
    shards.sort_by_key(|s| s.manifest.shard.index);
    for w in shards.windows(2) {
        if w[0].manifest.shard.index == w[1].manifest.shard.index {
            anyhow::bail!(
                "shard {} of {n} given twice: {} and {}",
                w[0].manifest.shard.index,
                w[0].dir.display(),
                w[1].dir.display()
            );
        }
    }
    let have: Vec<u64> = shards.iter().map(|s| s.manifest.shard.index).collect();
    let missing: Vec<String> = (0..n)
        .filter(|i| !have.contains(i))
        .map(|i| {
            let last = m0.phases.last().map(|p| (p.phase.clone(), p.planned_items));
            match last {
                Some((name, planned)) => {
                    let (a, b) = slice(planned, ShardSpec { index: i, count: n });
                    format!("shard {i} ({name} items {a}..{b})")
                }
                None => format!("shard {i}"),
            }
        })
        .collect();
    anyhow::ensure!(
        missing.is_empty(),
        "incomplete set of {n} shards: missing {}; given {}",
        missing.join(", "),
        shards
            .iter()
            .map(|s| format!("{} = shard {}", s.dir.display(), s.manifest.shard.index))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(shards)
}

/// Merges a complete set of shards into the dataset `path` (what `generate` writes there).
/// `topup` supplies an executor should the shards hold too few successes.
pub fn merge_into(
    shards: &[ShardDir],
    path: &Path,
    topup: &mut dyn FnMut(&Config) -> anyhow::Result<Box<dyn Executor>>,
) -> anyhow::Result<(Generated, u64)> {
    let first = &shards[0];
    let cfg = first.config()?;
    let variant = first.variant();
    let seed = first.manifest.seed;
    let specs = phases(&cfg, variant);
    let mut w = DatasetWriter::create(
        path,
        Provenance {
            seed,
            config_toml: first.manifest.config_toml.clone(),
        },
        &cfg,
    )?;
    let mut walks: Vec<PhaseWalk> = Vec::new();
    let mut computed = 0;
    let mut exec: Option<Box<dyn Executor>> = None;
    let last = specs.len() - 1;
    for (i, spec) in specs.iter().enumerate() {
        let demos = walks.last().map(|w| w.kept.clone()).unwrap_or_default();
        let kind = spec.kind(&demos);
        let mut walk = PhaseWalk::new(*spec, i < last || !spec.sliced());
        if i < last {
            // Every shard computed this phase in full: they must agree bit for bit.
            let sha0 = &first.manifest.phases[i].sha256;
            for s in &shards[1..] {
                let sha = &s.manifest.phases[i].sha256;
                anyhow::ensure!(
                    sha == sha0,
                    "{}'s {} (sha256 {}…) differ from {}'s ({}…): the shards did not compute \
                     the same {}; were they built from different vfaug sources?",
                    s.dir.display(),
                    spec.name(),
                    sha.get(..12).unwrap_or(sha),
                    first.dir.display(),
                    sha0.get(..12).unwrap_or(sha0),
                    spec.name()
                );
            }
            for s in &shards[1..] {
                s.part(i, &kind)?;
            }
            walk.feed(&first.part(i, &kind)?, &kind, &mut w)?;
        } else {
            for s in shards {
                // Every part is read and checked, also those past the point the target is met.
                let part = s.part(i, &kind)?;
                if !walk.done() {
                    walk.feed(&part, &kind, &mut w)
                        .with_context(|| format!("merging {}", s.dir.display()))?;
                }
            }
            if !walk.done() && !spec.sliced() {
                // Deferred by every shard: the rounds run here, as `generate` runs them.
                if exec.is_none() {
                    exec = Some(topup(&cfg)?);
                }
                let e = exec
                    .as_mut()
                    .context("no executor for the on-policy rounds")?;
                let before = walk.attempted;
                walk_on_policy(
                    &cfg,
                    e.as_mut(),
                    seed,
                    &demos,
                    &mut walk,
                    &mut w,
                    &path.with_extension("learners.tmp"),
                    true,
                    &mut |_, round| round(),
                )?;
                computed += walk.attempted - before;
            }
            if !walk.done() {
                if exec.is_none() {
                    exec = Some(topup(&cfg)?);
                }
                eprintln!(
                    "the shards' {} planned {} hold {} of {} successes: computing the rest here",
                    spec.planned_items(),
                    spec.name(),
                    walk.kept_count,
                    spec.want
                );
                if let Some(e) = exec.as_mut() {
                    computed += top_up(&cfg, e.as_mut(), seed, &kind, &mut walk, &mut w)?;
                }
            }
        }
        walk.finish()?;
        walks.push(walk);
    }
    drop(exec);
    let counts = w.finish()?;
    let summary = summary(variant, seed, &walks, &counts);
    Ok((
        Generated {
            counts,
            summary,
            exec: ExecStats::default(),
        },
        computed,
    ))
}

/// `vfaug generate --shard-index I --shard-count N` (or from the scheduler's environment).
pub fn generate_shard_cmd(
    args: &crate::cli::GenerateArgs,
    cfg: &Config,
    seed: u64,
    shard: &Resolved,
) -> anyhow::Result<()> {
    eprintln!(
        "shard {} of {} (from {})",
        shard.spec.index, shard.spec.count, shard.source
    );
    let t0 = std::time::Instant::now();
    let mut exec = args.pool.executor(cfg)?;
    let workers = exec.workers();
    let (m, es) = generate_shard(
        cfg,
        exec.as_mut(),
        seed,
        args.variant,
        shard,
        &args.out,
        args.force,
        args.common.quiet,
    )?;
    drop(exec);
    let secs = t0.elapsed().as_secs_f64();
    let manifest_sha = crate::generate::variant::sha256_file(&args.out.join(MANIFEST))?;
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
    println!(
        "generate ({}) shard {} of {}: {} in {secs:.1} s -> {}",
        args.variant.name(),
        m.shard.index,
        m.shard.count,
        phases.join("; "),
        args.out.display()
    );
    if args.common.json {
        crate::print_json(&json!({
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
            "redispatched": es.redispatched,
            "seconds": secs,
        }))?;
    }
    Ok(())
}

/// The `vfaug merge` command.
pub fn merge_cmd(args: &crate::cli::MergeArgs) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    let data_path = args.out.join("dataset.mcap");
    crate::util::output::check_writable(&data_path, args.force)?;
    let shards = args
        .shards
        .iter()
        .map(|d| ShardDir::open(d))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let shards = check_set(shards)?;
    let pool = args.pool.clone();
    let (g, computed) = merge_into(&shards, &data_path, &mut |cfg| pool.executor(cfg))?;
    let sha = crate::generate::variant::sha256_file(&data_path)?;
    let secs = t0.elapsed().as_secs_f64();
    let mut s = g.summary;
    s["shards"] = json!(shards.len());
    s["items_computed_by_merge"] = json!(computed);
    s["sha256"] = json!(sha);
    s["dataset"] = json!(data_path.display().to_string());
    s["seconds"] = json!(secs);
    let text = serde_json::to_string_pretty(&s).context("encoding the summary")?;
    write_atomic(&args.out.join("summary.json"), text.as_bytes())?;
    let c = &g.counts;
    println!(
        "merge: {} shards -> {} ({} trajectories: {} demo, {} field, {} rnd; {} transitions; \
         sha256 {}) in {secs:.1} s{}",
        shards.len(),
        data_path.display(),
        c.episodes(),
        c.by_source[0],
        c.by_source[1],
        c.by_source[2],
        c.transitions,
        &sha[..12],
        if computed > 0 {
            format!(", {computed} items computed here")
        } else {
            String::new()
        }
    );
    if args.json {
        crate::print_json(&s)?;
    }
    Ok(())
}

/// Verifies a shard directory: manifest, every part's sha256 and checksum, and that each part
/// holds exactly the outcomes of its item range. Returns a JSON description.
pub fn verify_shard(dir: &Path) -> anyhow::Result<serde_json::Value> {
    let s = ShardDir::open(dir)?;
    let cfg = s.config()?;
    let specs = phases(&cfg, s.variant());
    let mut demos: Vec<Episode> = Vec::new();
    let mut out = Vec::new();
    for (i, spec) in specs.iter().enumerate() {
        let kind = spec.kind(&demos);
        let part = s.part(i, &kind)?;
        out.push(
            json!({"phase": spec.name(), "items": [part.start, part.end],
            "kept": part.set.episodes.len(), "sha256": s.manifest.phases[i].sha256}),
        );
        if i + 1 < specs.len() {
            demos = part.set.episodes;
        }
    }
    Ok(json!({
        "kind": "shard",
        "shard_index": s.manifest.shard.index,
        "shard_count": s.manifest.shard.count,
        "config_sha256": s.manifest.config_sha256,
        "phases": out,
    }))
}

/// Verifies a dataset file: the MCAP reader checks chunk and summary CRCs, ours the episode
/// order, lengths, values and the metadata counts.
pub fn verify_dataset(path: &Path) -> anyhow::Result<serde_json::Value> {
    let d = crate::dataset::mcap::read_dataset(path)?;
    let transitions: u64 = d.episodes.iter().map(|e| e.actions.len() as u64).sum();
    let meta = |k: &str| d.metadata.get(k).and_then(|v| v.parse::<u64>().ok());
    anyhow::ensure!(
        meta("transitions") == Some(transitions),
        "{}: {transitions} transitions, the metadata says {:?}",
        path.display(),
        d.metadata.get("transitions")
    );
    anyhow::ensure!(
        meta("episodes") == Some(d.episodes.len() as u64),
        "{}: {} episodes, the metadata says {:?}",
        path.display(),
        d.episodes.len(),
        d.metadata.get("episodes")
    );
    Ok(json!({
        "kind": "dataset",
        "episodes": d.episodes.len(),
        "transitions": transitions,
        "sha256": crate::generate::variant::sha256_file(path)?,
    }))
}

/// The `vfaug verify` command.
pub fn verify_cmd(args: &crate::cli::VerifyArgs) -> anyhow::Result<()> {
    let p = &args.path;
    let mut j = if p.is_dir() {
        if p.join(MANIFEST).exists() {
            verify_shard(p)?
        } else if p.join("dataset.mcap").exists() {
            let data = p.join("dataset.mcap");
            let mut j = verify_dataset(&data)?;
            // The summary written beside the dataset names its sha256: they must agree.
            let sp = p.join("summary.json");
            if sp.exists() {
                let text = std::fs::read_to_string(&sp)
                    .with_context(|| format!("reading {}", sp.display()))?;
                let s: serde_json::Value = serde_json::from_str(&text)
                    .with_context(|| format!("{} is not JSON", sp.display()))?;
                let want = s["sha256"].as_str().unwrap_or_default();
                anyhow::ensure!(
                    want == j["sha256"].as_str().unwrap_or_default(),
                    "{}: sha256 {} but {} says {want:?}",
                    data.display(),
                    j["sha256"],
                    sp.display()
                );
                j["summary_sha256_matches"] = json!(true);
            }
            j
        } else {
            anyhow::bail!(
                "{}: neither a shard directory ({MANIFEST}) nor an output directory \
                 (dataset.mcap)",
                p.display()
            )
        }
    } else {
        let mut head = [0u8; 8];
        let n = std::fs::File::open(p)
            .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
            .with_context(|| format!("reading {}", p.display()))?;
        if &head[..n.min(8)] == b"VFAUGEPS" {
            let set = EpisodeSet::read(p)?;
            json!({"kind": "episodes", "episodes": set.episodes.len(),
                "attempted": set.attempted, "sha256": crate::generate::variant::sha256_file(p)?})
        } else {
            verify_dataset(p)?
        }
    };
    j["path"] = json!(p.display().to_string());
    j["ok"] = json!(true);
    println!("{}: ok ({})", p.display(), j["kind"].as_str().unwrap_or(""));
    if args.json {
        crate::print_json(&j)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn slices_tile_the_planned_items_for_any_count() {
        for planned in [0u64, 1, 7, 20, 608] {
            for count in 1..=9 {
                let mut next = 0;
                for index in 0..count {
                    let (a, b) = slice(planned, ShardSpec { index, count });
                    assert_eq!(a, next);
                    assert!(b >= a);
                    next = b;
                }
                assert_eq!(next, planned);
            }
        }
    }

    #[test]
    fn slurm_array_offsets_and_steps_map_to_dense_indices() {
        let r = resolve(
            None,
            None,
            &env(&[
                ("SLURM_ARRAY_TASK_ID", "5"),
                ("SLURM_ARRAY_TASK_MIN", "3"),
                ("SLURM_ARRAY_TASK_MAX", "7"),
                ("SLURM_ARRAY_TASK_COUNT", "3"),
                ("SLURM_ARRAY_TASK_STEP", "2"),
            ]),
        )
        .expect("valid")
        .expect("sharded");
        assert_eq!(r.spec, ShardSpec { index: 1, count: 3 });
        assert!(r.source.contains("Slurm"), "{}", r.source);
        // A list like --array=1,5,7 is not a dense range.
        let e = resolve(
            None,
            None,
            &env(&[
                ("SLURM_ARRAY_TASK_ID", "5"),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_MAX", "7"),
                ("SLURM_ARRAY_TASK_COUNT", "3"),
            ]),
        )
        .expect_err("not contiguous");
        assert!(e.to_string().contains("contiguous"), "{e}");
    }

    #[test]
    fn kubernetes_index_needs_a_count_and_flags_must_agree_with_the_environment() {
        let k8s = env(&[("JOB_COMPLETION_INDEX", "2"), ("VFAUG_SHARD_COUNT", "4")]);
        let r = resolve(None, None, &k8s).expect("ok").expect("sharded");
        assert_eq!(r.spec, ShardSpec { index: 2, count: 4 });
        assert!(resolve(Some(2), Some(4), &k8s).is_ok());
        let e = resolve(Some(0), Some(4), &k8s).expect_err("contradiction");
        assert!(e.to_string().contains("contradicts"), "{e}");
        let e = resolve(None, None, &env(&[("JOB_COMPLETION_INDEX", "2")])).expect_err("count");
        assert!(e.to_string().contains("VFAUG_SHARD_COUNT"), "{e}");
        let e = resolve(Some(3), Some(3), &env(&[])).expect_err("range");
        assert!(e.to_string().contains("out of range"), "{e}");
        assert_eq!(resolve(None, None, &env(&[])).expect("ok"), None);
        let e = resolve(None, None, &env(&[("SLURM_ARRAY_TASK_ID", "x")])).expect_err("parse");
        assert!(e.to_string().contains("SLURM_ARRAY_TASK_ID"), "{e}");
    }
}
