//! The job queue on disk: a job's spec and state files, and the committed units a job is built
//! from (each an episode file with a sidecar naming its sha256), so a restarted daemon resumes
//! where the last one committed.

use crate::Context;
use crate::generate::part::Part;
use serde::{Deserialize, Serialize};
use std::path::Path;
use vfaug_protocol::episodes::{EpisodeSet, write_atomic};

/// A job as submitted (`job.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    /// Job id (`j000001`, …), in submission order.
    pub id: String,
    /// Dataset variant (`w-aug`, `wo-aug`, `rnd`).
    pub variant: String,
    /// Run seed.
    pub seed: u64,
    /// SHA-256 of `config.toml`.
    pub config_sha256: String,
    /// Where the configuration came from (the client's file name).
    pub source: String,
}

/// A job's state (`state.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobState {
    /// `queued`, `running`, `done`, `failed` or `cancelled`.
    pub state: String,
    /// The dataset's sha256 (done).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sha256: Option<String>,
    /// The dataset's path (done).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<String>,
    /// Why it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Units computed by this daemon run and units replayed from disk (done).
    #[serde(default)]
    pub units_computed: u64,
    /// Committed units found on disk when the job (re)started.
    #[serde(default)]
    pub units_replayed: u64,
}

impl JobState {
    pub(crate) fn new(state: &str) -> Self {
        Self {
            state: state.into(),
            sha256: None,
            dataset: None,
            error: None,
            units_computed: 0,
            units_replayed: 0,
        }
    }
}

pub(crate) fn write_json<T: Serialize>(path: &Path, v: &T) -> crate::Result<()> {
    let text = serde_json::to_string_pretty(v).context("encoding JSON")?;
    write_atomic(path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))
}

pub(crate) fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> crate::Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not valid", path.display()))
}

/// A committed unit's sidecar (`units/P-START-END.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct UnitMeta {
    phase: usize,
    start: u64,
    end: u64,
    sha256: String,
    rollout_info: Vec<[f32; 5]>,
}

pub(crate) fn unit_name(phase: usize, start: u64, end: u64) -> String {
    format!("{phase}-{start:012}-{end:012}")
}

/// The committed unit of `phase` starting at `start`, if there is one.
pub(crate) fn find_unit(units: &Path, phase: usize, start: u64) -> crate::Result<Option<Part>> {
    let prefix = format!("{phase}-{start:012}-");
    let Ok(rd) = std::fs::read_dir(units) else {
        return Ok(None);
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !(name.starts_with(&prefix) && name.ends_with(".json")) {
            continue;
        }
        let meta: UnitMeta = read_json(&e.path())?;
        let vfe = e.path().with_extension("vfe");
        let bytes = std::fs::read(&vfe).with_context(|| format!("reading {}", vfe.display()))?;
        crate::ensure!(
            crate::util::hash::sha256_hex(&bytes) == meta.sha256,
            "{}: sha256 differs from its sidecar's",
            vfe.display()
        );
        let set = EpisodeSet::from_bytes(&bytes, &vfe.display().to_string())?;
        return Ok(Some(Part {
            start: meta.start,
            end: meta.end,
            set,
            rollout_info: Part::info_from_rows(&meta.rollout_info),
        }));
    }
    Ok(None)
}

pub(crate) fn commit_unit(units: &Path, phase: usize, part: &Part) -> crate::Result<()> {
    std::fs::create_dir_all(units).with_context(|| format!("creating {}", units.display()))?;
    let name = unit_name(phase, part.start, part.end);
    let bytes = part.set.to_bytes();
    let vfe = units.join(format!("{name}.vfe"));
    write_atomic(&vfe, &bytes).with_context(|| format!("writing {}", vfe.display()))?;
    let meta = UnitMeta {
        phase,
        start: part.start,
        end: part.end,
        sha256: crate::util::hash::sha256_hex(&bytes),
        rollout_info: part
            .rollout_info
            .iter()
            .map(|i| {
                let d = i.distance;
                [i.uniform as u8 as f32, d[0], d[1], d[2], d[3]]
            })
            .collect(),
    };
    // The sidecar last: its presence is the commit.
    write_json(&units.join(format!("{name}.json")), &meta)
}

/// Removes temporary dataset files a killed daemon left behind.
pub(crate) fn remove_stale_tmp(dir: &Path) {
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            if n.starts_with('.') && n.ends_with(".tmp") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}
