//! Per-feature statistics of the LeRobot export (`meta/stats.json` and the episodes' own) and
//! the frame view of an episode they are computed over.

use serde_json::json;
use std::collections::BTreeMap;
use vfaug_protocol::episodes::Episode;
use vfaug_protocol::layout::{ACTION_DIM, OBS_DIM};

/// Per-element statistics of a feature over a set of rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    /// Minimum per element.
    pub min: Vec<f64>,
    /// Maximum per element.
    pub max: Vec<f64>,
    /// Mean per element.
    pub mean: Vec<f64>,
    /// Population standard deviation per element (numpy's default).
    pub std: Vec<f64>,
    /// Rows.
    pub count: u64,
}

impl Stats {
    pub(super) fn json(&self) -> serde_json::Value {
        json!({"min": self.min, "max": self.max, "mean": self.mean, "std": self.std,
               "count": [self.count]})
    }
}

/// [`Stats`] accumulated row by row, so a whole dataset's need not be in memory.
#[derive(Debug, Clone)]
pub(super) struct StatsAcc {
    pub(super) min: Vec<f64>,
    pub(super) max: Vec<f64>,
    pub(super) sum: Vec<f64>,
    pub(super) sq: Vec<f64>,
    pub(super) count: u64,
}

impl StatsAcc {
    pub(super) fn new(dim: usize) -> Self {
        Self {
            min: vec![f64::INFINITY; dim],
            max: vec![f64::NEG_INFINITY; dim],
            sum: vec![0.0; dim],
            sq: vec![0.0; dim],
            count: 0,
        }
    }

    pub(super) fn add(&mut self, r: &[f64]) {
        for (i, &v) in r.iter().enumerate().take(self.min.len()) {
            self.min[i] = self.min[i].min(v);
            self.max[i] = self.max[i].max(v);
            self.sum[i] += v;
            self.sq[i] += v * v;
        }
        self.count += 1;
    }

    pub(super) fn stats(&self) -> Stats {
        let n = self.count.max(1) as f64;
        let mean: Vec<f64> = self.sum.iter().map(|s| s / n).collect();
        let std = self
            .sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| (q / n - m * m).max(0.0).sqrt())
            .collect();
        let (mut min, mut max) = (self.min.clone(), self.max.clone());
        if self.count == 0 {
            min.fill(0.0);
            max.fill(0.0);
        }
        Stats {
            min,
            max,
            mean,
            std,
            count: self.count,
        }
    }
}

/// The scalar frame features in file order: name, dtype.
pub(super) const SCALARS: [(&str, &str); 5] = [
    ("timestamp", "float32"),
    ("frame_index", "int64"),
    ("episode_index", "int64"),
    ("index", "int64"),
    ("task_index", "int64"),
];

/// One episode on its way to the files: its index, its first frame in the dataset, and its RGB
/// frames as PNG (`pngs[camera][frame]`, cameras in the export's camera order).
pub(super) struct EpisodeFrames<'a> {
    pub(super) index: usize,
    pub(super) from: usize,
    pub(super) ep: &'a Episode,
    pub(super) pngs: Vec<Vec<Vec<u8>>>,
}

impl EpisodeFrames<'_> {
    /// timestamp, frame_index, episode_index, index, task_index of the episode's frame `f`.
    pub(super) fn scalars(&self, f: usize, dt: f64) -> [f64; 5] {
        let ff = f as f64;
        [
            (ff * dt) as f32 as f64,
            ff,
            self.index as f64,
            (self.from + f) as f64,
            0.0,
        ]
    }

    pub(super) fn len(&self) -> usize {
        self.ep.actions.len()
    }
}

/// Accumulated statistics of every frame feature (observation.state, action, the scalars).
pub(super) struct FeatureStats {
    pub(super) state: StatsAcc,
    pub(super) action: StatsAcc,
    pub(super) scalars: Vec<StatsAcc>,
}

impl FeatureStats {
    pub(super) fn new() -> Self {
        Self {
            state: StatsAcc::new(OBS_DIM),
            action: StatsAcc::new(ACTION_DIM),
            scalars: vec![StatsAcc::new(1); SCALARS.len()],
        }
    }

    pub(super) fn add(&mut self, e: &EpisodeFrames, dt: f64) {
        let f64s = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
        e.ep.obs.iter().for_each(|o| self.state.add(&f64s(o)));
        e.ep.actions.iter().for_each(|a| self.action.add(&f64s(a)));
        for f in 0..e.len() {
            let row = e.scalars(f, dt);
            for (acc, v) in self.scalars.iter_mut().zip(row) {
                acc.add(&[v]);
            }
        }
    }

    pub(super) fn stats(&self) -> BTreeMap<String, Stats> {
        let mut m = BTreeMap::new();
        m.insert("observation.state".to_string(), self.state.stats());
        m.insert("action".to_string(), self.action.stats());
        for ((name, _), acc) in SCALARS.iter().zip(&self.scalars) {
            m.insert(name.to_string(), acc.stats());
        }
        m
    }
}
