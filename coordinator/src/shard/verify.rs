//! `verify`: re-checking a dataset, an episode file or a shard directory.

use crate::generate::plan::phases;
use crate::shard::manifest::ShardDir;
use serde_json::json;
use std::path::Path;
use vfaug_protocol::episodes::Episode;

/// Verifies a shard directory: manifest, every part's sha256 and checksum, and that each part
/// holds exactly the outcomes of its item range. Returns a JSON description.
pub fn verify_shard(dir: &Path) -> crate::Result<serde_json::Value> {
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
pub fn verify_dataset(path: &Path) -> crate::Result<serde_json::Value> {
    let d = crate::dataset::mcap::read_dataset(path)?;
    let transitions: u64 = d.episodes.iter().map(|e| e.actions.len() as u64).sum();
    let meta = |k: &str| d.metadata.get(k).and_then(|v| v.parse::<u64>().ok());
    crate::ensure!(
        meta("transitions") == Some(transitions),
        "{}: {transitions} transitions, the metadata says {:?}",
        path.display(),
        d.metadata.get("transitions")
    );
    crate::ensure!(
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
        "sha256": crate::util::hash::sha256_file(path)?,
    }))
}
