//! `summary.json`: what a run produced, one type written by every path that builds a dataset
//! (`generate`, `merge`, `serve`). The dataset facts are the same on every path for the same
//! configuration and seed and go into `summary.json`, byte for byte the same; the run facts
//! (time, workers, restarts, memory, shards, job) are those of the path and go into `run.json`
//! beside it. `--json` prints both together.

use crate::dataset::mcap::DatasetCounts;
use crate::generate::part::PhaseWalk;
use crate::generate::plan::{PhaseKind, Variant};
use crate::generate::rollouts::RolloutReport;
use crate::{Context, Result};
use serde::Serialize;
use std::path::Path;
use vfaug_protocol::Config;

/// The file beside `summary.json` with the run's facts.
pub const RUN_FILE: &str = "run.json";

/// Trajectories by source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct BySource {
    /// Planned demonstrations.
    pub demo: u64,
    /// Velocity-field (or on-policy) recoveries.
    pub field: u64,
    /// Demonstrations from random starts.
    pub rnd: u64,
}

/// A dataset's summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The variant's name (`w/ aug`, `w/o aug`, `rnd`).
    pub variant: String,
    /// Run seed.
    pub seed: u64,
    /// Demonstrations planned (attempted).
    pub demos_planned: u64,
    /// Demonstrations kept.
    pub demos_kept: u64,
    /// The recoveries' sampling strategy (variants with recoveries only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub strategy: Option<String>,
    /// Field rollouts' acceptance and convergence.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rollouts: Option<RolloutReport>,
    /// One entry per on-policy round (`field.strategy = "on-policy"`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub on_policy_rounds: Option<Vec<serde_json::Value>>,
    /// Trajectories written.
    pub trajectories: u64,
    /// Trajectories by source.
    pub by_source: BySource,
    /// Transitions written.
    pub transitions: u64,
    /// SHA-256 of the dataset file.
    pub sha256: String,
    /// The dataset file.
    pub dataset: String,
    /// Facts of the run that wrote it.
    #[serde(flatten)]
    pub run: RunFacts,
}

/// How the run that wrote a dataset went: each path fills what it knows.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RunFacts {
    /// Wall time (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    /// Transitions per second of wall time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transitions_per_s: Option<f64>,
    /// Worker processes (0 in-process).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub workers: Option<usize>,
    /// Of them, the workers given shards at once (the others stood by as spares): at most the
    /// cores this process may use.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub active_workers: Option<usize>,
    /// Worker processes started in all.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub workers_started: Option<u64>,
    /// Shards dispatched again after a worker died or hung.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub redispatched: Option<u64>,
    /// Messages rejected by validation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rejected_messages: Option<u64>,
    /// Valid messages ignored as stale.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stale_messages: Option<u64>,
    /// Wall time inside the executor's jobs (s); the rest is the coordinator alone, between
    /// the phases and opening and closing the file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub executor_seconds: Option<f64>,
    /// Time the active workers were without a shard during those jobs (s; a pool's only): the
    /// integral of the active workers not holding one — dispatch latency and the jobs' start and
    /// tail. Spares standing by are not counted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub worker_idle_seconds: Option<f64>,
    /// The share of the CPU time the machine's work asked for during the run that the
    /// hypervisor gave to another guest ("steal", `util::cpu`; Linux only): on a virtual
    /// machine, why the same run takes longer today.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_steal_share: Option<f64>,
    /// CPU time of this process during the run (s), all its threads: the whole job in-process,
    /// the coordinator's own part on a pool (with cameras, its render threads too; `vfaug bench
    /// pool` reads the bound on the workers one coordinator feeds from its loop's thread alone).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coordinator_cpu_seconds: Option<f64>,
    /// The iceoryx2 prefix of the run's shared-memory files.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_prefix: Option<String>,
    /// The coordinator's peak resident set size (KiB).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coordinator_peak_rss_kb: Option<u64>,
    /// Shards merged (`merge`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shards: Option<usize>,
    /// Items the merge computed itself (`merge`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub items_computed_by_merge: Option<u64>,
    /// The job (`serve`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job: Option<String>,
}

/// What the phases of a run kept, before the file is hashed.
#[derive(Debug, Clone, PartialEq)]
pub struct Built {
    /// The variant.
    pub variant: Variant,
    /// Run seed.
    pub seed: u64,
    /// Demonstrations attempted and kept.
    pub demos: (u64, u64),
    /// The recoveries' strategy, if the variant has recoveries.
    pub strategy: Option<String>,
    /// Field rollouts' statistics.
    pub rollouts: Option<RolloutReport>,
    /// On-policy rounds' log.
    pub on_policy_rounds: Option<Vec<serde_json::Value>>,
    /// Counts written.
    pub counts: DatasetCounts,
}

impl Built {
    /// What walking `walks` (the phases of `variant`, in order) kept; `rounds` is the log of
    /// the on-policy rounds computed, if the run has them.
    pub fn of_walks(
        cfg: &Config,
        variant: Variant,
        seed: u64,
        walks: &[PhaseWalk],
        rounds: Option<Vec<serde_json::Value>>,
        counts: DatasetCounts,
    ) -> Self {
        let second = walks.get(1);
        let rollouts = second
            .filter(|w| w.spec().kind == PhaseKind::Rollouts)
            .map(|w| w.stats.report());
        Self {
            variant,
            seed,
            demos: walks
                .first()
                .map_or((0, 0), |w| (w.attempted, w.kept_count)),
            strategy: second.map(|_| cfg.field.strategy.name().to_string()),
            rollouts,
            on_policy_rounds: rounds,
            counts,
        }
    }

    /// The summary of the file at `path`, with the run's facts; its `sha256` is the one the
    /// writer took while writing the file.
    pub fn summary(&self, path: &Path, run: RunFacts) -> Summary {
        let c = &self.counts;
        Summary {
            variant: self.variant.name().to_string(),
            seed: self.seed,
            demos_planned: self.demos.0,
            demos_kept: self.demos.1,
            strategy: self.strategy.clone(),
            rollouts: self.rollouts.clone(),
            on_policy_rounds: self.on_policy_rounds.clone(),
            trajectories: c.episodes(),
            by_source: BySource {
                demo: c.by_source[0],
                field: c.by_source[1],
                rnd: c.by_source[2],
            },
            transitions: c.transitions,
            sha256: c.sha256.clone(),
            dataset: path.display().to_string(),
            run,
        }
    }
}

impl Summary {
    /// As JSON, keys in sorted order (as `summary.json` has always had them).
    pub fn json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }

    /// The dataset's facts alone, as `summary.json` holds them: the same bytes for the same
    /// configuration and seed whatever the path (`generate`, `merge`, `serve`), the worker count,
    /// the faults or the output directory (the dataset is named relative to the summary).
    pub fn dataset_json(&self) -> serde_json::Value {
        let mut s = self.clone();
        s.run = RunFacts::default();
        s.dataset = Path::new(&self.dataset).file_name().map_or_else(
            || self.dataset.clone(),
            |n| n.to_string_lossy().into_owned(),
        );
        serde_json::to_value(&s).unwrap_or(serde_json::Value::Null)
    }

    /// The run's facts (time, workers, restarts, memory, shared-memory prefix, the dataset's
    /// full path), as `run.json` holds them.
    pub fn run_json(&self) -> serde_json::Value {
        let mut j = serde_json::to_value(&self.run).unwrap_or(serde_json::Value::Null);
        j["dataset"] = serde_json::json!(self.dataset);
        j
    }

    /// Writes `summary.json` ([`Self::dataset_json`]) at `path` and `run.json`
    /// ([`Self::run_json`]) beside it, each atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        for (p, j) in [
            (path.to_path_buf(), self.dataset_json()),
            (path.with_file_name(RUN_FILE), self.run_json()),
        ] {
            let text = serde_json::to_string_pretty(&j).context("encoding the summary")?;
            vfaug_protocol::episodes::write_atomic(&p, text.as_bytes())
                .with_context(|| format!("writing {}", p.display()))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(run: RunFacts) -> Summary {
        Summary {
            variant: "w/ aug".into(),
            seed: 3,
            demos_planned: 5,
            demos_kept: 4,
            strategy: Some("around".into()),
            rollouts: None,
            on_policy_rounds: None,
            trajectories: 10,
            by_source: BySource {
                demo: 4,
                field: 6,
                rnd: 0,
            },
            transitions: 900,
            sha256: "ab".into(),
            dataset: "out/dataset.mcap".into(),
            run,
        }
    }

    #[test]
    fn keys_are_sorted_and_absent_facts_are_left_out() {
        let j = summary(RunFacts {
            seconds: Some(1.5),
            job: Some("j1".into()),
            ..RunFacts::default()
        })
        .json();
        let keys: Vec<&str> = j
            .as_object()
            .expect("object")
            .keys()
            .map(|k| k.as_str())
            .collect();
        let mut sorted = keys.clone();
        sorted.sort_unstable();
        assert_eq!(keys, sorted);
        assert_eq!(j["seconds"], 1.5);
        assert_eq!(j["job"], "j1");
        assert_eq!(j["by_source"]["field"], 6);
        assert!(j.get("rollouts").is_none() && j.get("workers").is_none());
    }

    #[test]
    fn summary_file_is_the_same_bytes_whatever_the_run_and_run_facts_go_beside_it() {
        let dir = std::env::temp_dir().join(format!("vfaug-summary-{}", std::process::id()));
        let write = |name: &str, run: RunFacts| {
            let d = dir.join(name);
            std::fs::create_dir_all(&d).expect("dir");
            let mut s = summary(run);
            s.dataset = d.join("dataset.mcap").display().to_string();
            s.write(&d.join("summary.json")).expect("write");
            let read = |f: &str| std::fs::read(d.join(f)).expect("read");
            (s, read("summary.json"), read(RUN_FILE))
        };
        let (a, sa, ra) = write(
            "a",
            RunFacts {
                seconds: Some(1.5),
                workers: Some(2),
                run_prefix: Some("vfaug_1_2_".into()),
                ..RunFacts::default()
            },
        );
        let (_, sb, _) = write(
            "b",
            RunFacts {
                seconds: Some(9.0),
                workers: Some(0),
                ..RunFacts::default()
            },
        );
        assert_eq!(sa, sb, "summary.json depends on the run");
        let back: serde_json::Value = serde_json::from_slice(&sa).expect("json");
        assert_eq!(back, a.dataset_json());
        assert_eq!(back["dataset"], "dataset.mcap");
        assert!(back.get("seconds").is_none() && back.get("run_prefix").is_none());
        let run: serde_json::Value = serde_json::from_slice(&ra).expect("json");
        assert_eq!(run["seconds"], 1.5);
        assert_eq!(run["workers"], 2);
        assert_eq!(run["dataset"], a.dataset.as_str());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
