//! `vfaug verify`: re-checks the checksums and completeness of a dataset, episode file or shard
//! directory.

use crate::Context;
use crate::shard::manifest::MANIFEST;
use crate::shard::verify::{verify_dataset, verify_shard};
use serde_json::json;
use vfaug_protocol::episodes::EpisodeSet;

/// Options of `vfaug verify`.
#[derive(Debug, Clone)]
pub struct VerifyOptions {
    /// A dataset (`.mcap`) or episode file, a shard directory, or an output directory holding
    /// `dataset.mcap` (and `summary.json`).
    pub path: std::path::PathBuf,
}

/// The `vfaug verify` command.
pub fn run(args: &VerifyOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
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
