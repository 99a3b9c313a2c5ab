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
use crate::shard::env::Resolved;
use crate::shard::manifest::{MANIFEST, Manifest, PhaseEntry, SHARD_FORMAT_VERSION, slice};
use std::path::Path;
use vfaug_protocol::Config;
use vfaug_protocol::episodes::{Episode, write_atomic};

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
