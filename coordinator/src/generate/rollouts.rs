//! Velocity-field rollouts around demonstrations, streamed into a dataset as they arrive, and
//! their acceptance and convergence statistics.

use crate::dataset::mcap::DatasetWriter;
use crate::exec::{ExecStats, Executor, Target};
use crate::util::stats;
use serde::Serialize;
use vfaug_protocol::Config;
use vfaug_protocol::episodes::Episode;
use vfaug_worker::job::{ItemResult, JobKind, RolloutInfo};

/// Acceptance and convergence statistics of a batch of rollouts.
#[derive(Debug, Clone, Default)]
pub struct RolloutStats {
    /// (near attempted, near kept, uniform attempted, uniform kept).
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

    /// The acceptance and convergence summary.
    pub fn report(&self) -> RolloutReport {
        let (att, ok) = self.totals();
        let med = |col: usize| {
            let v: Vec<f64> = self.distances.iter().map(|d| d[col] as f64).collect();
            1e3 * stats::median(&v)
        };
        let b = self.by_kind;
        let kind = |a: u64, k: u64| KindCount {
            attempted: a,
            kept: k,
            rate: stats::rate(k, a),
        };
        RolloutReport {
            rollouts_attempted: att,
            rollouts_kept: ok,
            acceptance_rate: stats::rate(ok, att),
            near: kind(b[0], b[1]),
            uniform: kind(b[2], b[3]),
            distance_median_mm: [med(0), med(1), med(2), med(3)],
        }
    }
}

/// Attempts and keeps of one kind of start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KindCount {
    /// Rollouts attempted.
    pub attempted: u64,
    /// Rollouts kept.
    pub kept: u64,
    /// `kept / attempted` (null when none was attempted).
    pub rate: f64,
}

/// The rollouts' acceptance and convergence, as `summary.json` holds it under `rollouts`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RolloutReport {
    /// Rollouts attempted.
    pub rollouts_attempted: u64,
    /// Rollouts kept.
    pub rollouts_kept: u64,
    /// `kept / attempted`.
    pub acceptance_rate: f64,
    /// Starts taken from the demonstration: the end effector displaced around τ (`around`) or
    /// the cube re-placed in the demonstration's world (`object`).
    pub near: KindCount,
    /// Starts uniform in the workspace.
    pub uniform: KindCount,
    /// Median distance to the reference (mm) at the start and after 10, 20 and 40 steps.
    pub distance_median_mm: [f64; 4],
}

impl RolloutReport {
    /// The one-line human summary.
    pub fn line(&self) -> String {
        let d = self.distance_median_mm;
        format!(
            "rollouts: {}/{} kept ({:.1} %); from τ {}/{}, uniform {}/{}; median distance \
             to τ {:.1} mm at the start, {:.1} after 10 steps, {:.1} after 20, {:.1} after 40",
            self.rollouts_kept,
            self.rollouts_attempted,
            100.0 * self.acceptance_rate,
            self.near.kept,
            self.near.attempted,
            self.uniform.kept,
            self.uniform.attempted,
            d[0],
            d[1],
            d[2],
            d[3]
        )
    }
}

/// Runs the rollouts around `demos` on `exec` and streams the kept ones into `out`, after
/// `unwritten` (demonstrations not yet in the file, written ahead of the rollouts; empty when
/// the demonstration phase already wrote them).
///
/// `unwritten` goes into the file a few episodes per merged rollout, the rollouts that come
/// back meanwhile held until it is all written: in one burst at the first result it kept a
/// pool's coordinator from dispatching while its workers ran dry.
#[allow(clippy::too_many_arguments)]
pub fn stream_rollouts(
    cfg: &Config,
    exec: &mut dyn Executor,
    demos: &[Episode],
    mut unwritten: &[Episode],
    seed: u64,
    target: Target,
    out: &mut DatasetWriter,
    mut on_done: impl FnMut(bool),
) -> crate::Result<(RolloutStats, ExecStats)> {
    /// Demonstrations written per merged rollout (each about twice a rollout's steps).
    const DEMOS_PER_RESULT: usize = 2;
    let mut stats = RolloutStats::default();
    let kind = JobKind::Rollouts {
        demos: demos.to_vec(),
    };
    let mut held: std::collections::VecDeque<Episode> = std::collections::VecDeque::new();
    let exec_stats = exec.run(cfg, seed, &kind, target, &mut |r| {
        let (now, later) = unwritten.split_at(unwritten.len().min(DEMOS_PER_RESULT));
        out.write_all(now)?;
        unwritten = later;
        stats.add(&r);
        let ok = r.outcome.is_ok();
        if let Ok(ep) = r.outcome {
            held.push_back(ep);
        }
        if unwritten.is_empty() {
            while let Some(ep) = held.pop_front() {
                out.write(&ep)?;
            }
        }
        on_done(ok);
        Ok(())
    })?;
    // Fewer rollouts than it took to write the demonstrations (or none asked for): the rest of
    // them, then the rollouts held back.
    out.write_all(unwritten)?;
    for ep in &held {
        out.write(ep)?;
    }
    Ok((stats, exec_stats))
}
