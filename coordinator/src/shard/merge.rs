//! `merge`: a complete set of shards walked in item order into the dataset an unsharded
//! `generate` writes, byte for byte.

use crate::Context;
use crate::dataset::mcap::{DatasetWriter, Provenance};
use crate::exec::{ExecStats, Executor};
use crate::generate::part::PhaseWalk;
use crate::generate::plan::phases;
use crate::generate::summary::Built;
use crate::generate::variant::Generated;
use crate::generate::walk::{top_up, walk_on_policy};
use crate::shard::manifest::ShardDir;
use std::path::Path;
use vfaug_protocol::Config;

/// Merges a complete set of shards into the dataset `path` (what `generate` writes there),
/// camera images (if any) rendered on `render_threads` (default: every core). `topup` supplies
/// an executor should the shards hold too few successes.
pub fn merge_into(
    shards: &[ShardDir],
    path: &Path,
    render_threads: Option<usize>,
    topup: &mut dyn FnMut(&Config) -> crate::Result<Box<dyn Executor>>,
) -> crate::Result<(Generated, u64)> {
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
    // Merging is the one job on its node: the images (if any) render on all of its cores, and
    // the file is written and its chunks compressed beside the reading of the shards.
    let cores = crate::util::cpu::cores();
    w.set_render_threads(render_threads.unwrap_or(cores));
    if cores > 1 {
        w.write_on_own_thread(cores)?;
    }
    let mut walks: Vec<PhaseWalk> = Vec::new();
    let mut computed = 0;
    let mut exec: Option<Box<dyn Executor>> = None;
    let mut rounds = None;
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
                crate::ensure!(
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
                rounds = Some(walk_on_policy(
                    &cfg,
                    e.as_mut(),
                    seed,
                    &demos,
                    &mut walk,
                    &mut w,
                    &path.with_extension("learners.tmp"),
                    true,
                    &mut |_, round| round(),
                )?);
                computed += walk.attempted - before;
            }
            if !walk.done() {
                if exec.is_none() {
                    exec = Some(topup(&cfg)?);
                }
                crate::note!(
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
    Ok((
        Generated {
            built: Built::of_walks(&cfg, variant, seed, &walks, rounds, counts),
            exec: ExecStats::default(),
        },
        computed,
    ))
}
