//! `verify`: re-checking a dataset, an episode file or a shard directory.

use crate::Context;
use crate::generate::plan::phases;
use crate::shard::manifest::{MANIFEST, ShardDir};
use serde_json::json;
use std::path::Path;
use vfaug_protocol::episodes::{Episode, EpisodeSet};

/// Options of `vfaug verify`.
#[derive(Debug, Clone)]
pub struct VerifyOptions {
    /// A dataset (`.mcap`) or episode file, a shard directory, or an output directory holding
    /// `dataset.mcap` (and `summary.json`).
    pub path: std::path::PathBuf,
}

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

/// The `vfaug verify` command.
pub fn verify_cmd(
    args: &VerifyOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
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
                crate::ensure!(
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
            crate::bail!(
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
                "attempted": set.attempted, "sha256": crate::util::hash::sha256_file(p)?})
        } else {
            verify_dataset(p)?
        }
    };
    j["path"] = json!(p.display().to_string());
    j["ok"] = json!(true);
    rep.line(format!(
        "{}: ok ({})",
        p.display(),
        j["kind"].as_str().unwrap_or("")
    ));
    rep.json(&j);
    Ok(())
}
