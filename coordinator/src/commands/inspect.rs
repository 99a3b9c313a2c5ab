//! `vfaug inspect`: a full validation pass over a dataset or an episode file, then a summary.

use crate::Context;
use crate::dataset::reader::*;

/// Options of `vfaug inspect`.
#[derive(Debug, Clone)]
pub struct InspectOptions {
    /// The dataset (MCAP) or demo file.
    pub file: std::path::PathBuf,
}

/// `vfaug inspect` of an episode (demo) file: its checksum and structure are verified by
/// reading it.
fn inspect_episode_file(
    args: &InspectOptions,
    size: u64,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let set = vfaug_protocol::episodes::EpisodeSet::read(&args.file)?;
    let mut by = [0u64; 3];
    for e in &set.episodes {
        by[e.id.source as usize] += 1;
    }
    let transitions = set.transitions();
    rep.line(format!(
        "{}: valid vfaug episode file, {} episodes ({} demo, {} field, {} rnd) of {} attempted, {} transitions, seed {}, {} bytes",
        args.file.display(),
        set.episodes.len(),
        by[0],
        by[1],
        by[2],
        set.attempted,
        transitions,
        set.seed,
        size
    ));
    rep.json(&serde_json::json!({
        "file": args.file.display().to_string(),
        "valid": true,
        "kind": "episodes",
        "episodes": set.episodes.len(),
        "attempted": set.attempted,
        "by_source": {"demo": by[0], "field": by[1], "rnd": by[2]},
        "transitions": transitions,
        "seed": set.seed,
        "bytes": size,
    }));
    Ok(())
}

/// The `vfaug inspect` command: a full validation pass (the data and summary section CRCs
/// first, then the mcap reader checks the chunk CRCs while decoding; our reader checks order,
/// lengths, finite values and counts), then a summary. An episode (demo) file is recognised by
/// its magic and verified by its SHA-256.
pub fn run(args: &InspectOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    let size = std::fs::metadata(&args.file)
        .with_context(|| format!("reading {}", args.file.display()))?
        .len();
    if &file_magic(&args.file)? == b"VFAUGEPS" {
        return inspect_episode_file(args, size, rep);
    }
    let d = read_dataset(&args.file)?;
    let mut by = [0u64; 3];
    let mut transitions = 0u64;
    for e in &d.episodes {
        by[e.id.source as usize] += 1;
        transitions += e.actions.len() as u64;
    }
    let m = &d.metadata;
    let get = |k: &str| m.get(k).cloned().unwrap_or_default();
    let transitions_meta: u64 = get("transitions").parse().unwrap_or(u64::MAX);
    crate::ensure!(
        transitions_meta == transitions,
        "{}: {transitions} transitions, the metadata says {transitions_meta}",
        args.file.display()
    );
    rep.line(format!(
        "{}: valid vfaug dataset v{} (layout v{}), {} episodes ({} demo, {} field, {} rnd), {} transitions, seed {}, config sha256 {}, {} bytes",
        args.file.display(),
        get("dataset_version"),
        get("layout_version"),
        d.episodes.len(),
        by[0],
        by[1],
        by[2],
        transitions,
        d.provenance.seed,
        &get("config_sha256").chars().take(12).collect::<String>(),
        size
    ));
    rep.json(&serde_json::json!({
        "file": args.file.display().to_string(),
        "valid": true,
        "dataset_version": get("dataset_version"),
        "layout_version": get("layout_version"),
        "episodes": d.episodes.len(),
        "by_source": {"demo": by[0], "field": by[1], "rnd": by[2]},
        "transitions": transitions,
        "seed": d.provenance.seed,
        "config_sha256": get("config_sha256"),
        // Files before the strategies were sampled `around`.
        "sampling_strategy": m.get("sampling_strategy").map_or("around", |s| s.as_str()),
        "bytes": size,
    }));
    Ok(())
}
