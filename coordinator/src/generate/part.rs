//! Parts and walks: the outcome of a contiguous range of one phase's items, and the walk that
//! feeds parts in item order with `generate`'s stopping rule. Any contiguous range can be
//! computed anywhere (its results depend only on config, seed and item id), so walking the
//! parts in order reproduces a single-machine run exactly.

use crate::Context;
use crate::dataset::mcap::DatasetWriter;
use crate::exec::{ExecStats, Executor, Target};
use crate::generate::plan::PhaseSpec;
use crate::generate::rollouts::RolloutStats;
use vfaug_protocol::Config;
use vfaug_protocol::episodes::{Episode, EpisodeId, EpisodeSet};
use vfaug_worker::job::{ItemResult, JobKind, RolloutInfo, item_id};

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
    pub fn push(&mut self, r: ItemResult) -> crate::Result<()> {
        crate::ensure!(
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
    ) -> crate::Result<(Self, ExecStats)> {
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
    pub fn info_rows(&self) -> Vec<[f32; 5]> {
        self.rollout_info
            .iter()
            .map(|i| {
                let d = i.distance;
                [i.uniform as u8 as f32, d[0], d[1], d[2], d[3]]
            })
            .collect()
    }
}

/// One item's outcome, in item order.
enum Outcome<'a> {
    Kept(&'a Episode),
    Rejected,
}

/// The outcomes of a part's items in order; fails if the part does not hold exactly one
/// outcome per item of its range, with the ids `kind` gives those items.
fn outcomes<'a>(part: &'a Part, kind: &JobKind) -> crate::Result<Vec<Outcome<'a>>> {
    let n = part
        .end
        .checked_sub(part.start)
        .context("range end before start")?;
    crate::ensure!(
        part.set.attempted as u64 == n,
        "{} items attempted, the range {}..{} has {n}",
        part.set.attempted,
        part.start,
        part.end
    );
    crate::ensure!(
        part.set.episodes.len() + part.set.rejected.len() == n as usize,
        "{} kept + {} rejected outcomes for {n} items",
        part.set.episodes.len(),
        part.set.rejected.len()
    );
    if matches!(kind, JobKind::Rollouts { demos } if demos.is_empty()) {
        crate::ensure!(n == 0, "rollout items without demonstrations");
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
            crate::bail!(
                "item {i} ({} {} k {}) has no outcome in the file",
                id.source.name(),
                id.demo_id,
                id.k
            );
        }
    }
    if matches!(kind, JobKind::Rollouts { .. }) {
        crate::ensure!(
            part.rollout_info.len() == n as usize,
            "{} rollout statistics for {n} items",
            part.rollout_info.len()
        );
    }
    Ok(out)
}

/// Checks that a part holds exactly the outcomes of its item range.
pub fn check_part(part: &Part, kind: &JobKind) -> crate::Result<()> {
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

    /// The phase walked.
    pub fn spec(&self) -> &PhaseSpec {
        &self.spec
    }

    /// Whether the walk keeps its episodes.
    pub fn retains(&self) -> bool {
        self.retain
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
    ) -> crate::Result<()> {
        crate::ensure!(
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
    pub fn finish(&self) -> crate::Result<()> {
        crate::ensure!(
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
