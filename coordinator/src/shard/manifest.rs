//! A shard directory on disk: its manifest, its parts (checked against the manifest's sha256s)
//! and the check that a set of shards is one complete run.

use crate::Context;
use crate::generate::part::{Part, check_part};
use crate::generate::plan::{Variant, phases};
use crate::shard::env::ShardSpec;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use vfaug_protocol::Config;
use vfaug_protocol::episodes::EpisodeSet;
use vfaug_worker::job::JobKind;

/// Name of a shard's manifest inside its directory.
pub const MANIFEST: &str = "manifest.json";
/// Version of the manifest format (a merge refuses other versions).
pub const SHARD_FORMAT_VERSION: u32 = 1;

/// A phase's entry in a manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseEntry {
    /// `demos` or `rollouts`.
    pub phase: String,
    /// `full`: computed by every shard up to the point the phase's target is met; `slice`:
    /// this shard's range of the phase's planned items.
    pub mode: String,
    /// The item range `[start, end)` of the part.
    pub items: [u64; 2],
    /// Items split between the shards (`slice` phases).
    pub planned_items: u64,
    /// Kept episodes in the part.
    pub kept: u64,
    /// The part's file, relative to the shard directory.
    pub file: String,
    /// SHA-256 of the part's file.
    pub sha256: String,
    /// Rollouts: `[uniform, d0, d10, d20, d40]` per item (statistics only, not in the dataset).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rollout_info: Vec<[f32; 5]>,
}

/// `manifest.json` of a shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Always `vfaug-shard`.
    pub format: String,
    /// [`SHARD_FORMAT_VERSION`].
    pub version: u32,
    /// The vfaug version that wrote it.
    pub vfaug_version: String,
    /// Dataset variant (`w-aug`, `wo-aug`, `rnd`).
    pub variant: String,
    /// Run seed.
    pub seed: u64,
    /// SHA-256 of `config_toml`.
    pub config_sha256: String,
    /// The configuration, as `generate` normalises it.
    pub config_toml: String,
    /// This shard.
    pub shard: ShardSpec,
    /// Where the index came from.
    pub shard_source: String,
    /// One entry per phase, in order.
    pub phases: Vec<PhaseEntry>,
}

/// The range of `planned` items shard `s` computes: contiguous, every item exactly once.
pub fn slice(planned: u64, s: ShardSpec) -> (u64, u64) {
    let at = |i: u64| ((planned as u128 * i as u128) / s.count as u128) as u64;
    (at(s.index), at(s.index + 1))
}

/// A shard directory whose manifest has been read and checked (the parts are read on demand).
#[derive(Debug, Clone)]
pub struct ShardDir {
    /// The directory.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: Manifest,
}

impl ShardDir {
    /// Reads and checks `dir/manifest.json` (format, version, config hash, phases).
    pub fn open(dir: &Path) -> crate::Result<Self> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "{}: no shard manifest ({MANIFEST}); is this the --out directory of a finished \
                 `vfaug generate --shard-index I --shard-count N`?",
                dir.display()
            )
        })?;
        let m: Manifest = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a valid shard manifest", path.display()))?;
        let bad = |what: String| crate::err!("{}: {what}", path.display());
        if m.format != "vfaug-shard" || m.version != SHARD_FORMAT_VERSION {
            return Err(bad(format!(
                "format {:?} version {}, this vfaug reads vfaug-shard version \
                 {SHARD_FORMAT_VERSION}",
                m.format, m.version
            )));
        }
        if crate::util::hash::sha256_hex(m.config_toml.as_bytes()) != m.config_sha256 {
            return Err(bad("config_sha256 does not match config_toml".into()));
        }
        let variant = Variant::from_arg(&m.variant).ok_or_else(|| {
            bad(format!(
                "unknown variant {:?} (expected w-aug, wo-aug or rnd)",
                m.variant
            ))
        })?;
        if m.shard.count == 0 || m.shard.index >= m.shard.count {
            return Err(bad(format!(
                "shard {} of {} is out of range",
                m.shard.index, m.shard.count
            )));
        }
        let cfg = Config::from_toml_str(&m.config_toml, &path.display().to_string())?;
        let specs = phases(&cfg, variant);
        let names: Vec<&str> = specs.iter().map(|s| s.name()).collect();
        let got: Vec<&str> = m.phases.iter().map(|p| p.phase.as_str()).collect();
        if names != got {
            return Err(bad(format!(
                "phases {got:?}, the variant {} has {names:?}",
                m.variant
            )));
        }
        for (i, (p, spec)) in m.phases.iter().zip(&specs).enumerate() {
            let last = i + 1 == specs.len();
            let [a, b] = p.items;
            let ok = if last && !spec.sliced() {
                p.mode == "deferred" && (a, b) == (0, 0) && p.kept == 0
            } else if last {
                p.mode == "slice"
                    && p.planned_items == spec.planned_items()
                    && (a, b) == slice(p.planned_items, m.shard)
            } else {
                p.mode == "full" && a == 0 && p.kept == spec.want
            };
            if !ok {
                return Err(bad(format!(
                    "phase {} (mode {}, items {a}..{b}, {} kept) is not what shard {} of {} of \
                     this configuration computes",
                    p.phase, p.mode, p.kept, m.shard.index, m.shard.count
                )));
            }
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest: m,
        })
    }

    /// The variant (checked by [`ShardDir::open`]).
    pub fn variant(&self) -> Variant {
        Variant::from_arg(&self.manifest.variant).unwrap_or(Variant::WAug)
    }

    /// The configuration.
    pub fn config(&self) -> crate::Result<Config> {
        Ok(Config::from_toml_str(
            &self.manifest.config_toml,
            &self.dir.join(MANIFEST).display().to_string(),
        )?)
    }

    /// Reads phase `i`'s part, checking its sha256 against the manifest, its own checksum, and
    /// that it holds exactly the outcomes of its item range (`kind` gives the items' ids).
    pub fn part(&self, i: usize, kind: &JobKind) -> crate::Result<Part> {
        let e = &self.manifest.phases[i];
        let path = self.dir.join(&e.file);
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        let sha = crate::util::hash::sha256_hex(&bytes);
        crate::ensure!(
            sha == e.sha256,
            "{}: sha256 {}… but the manifest says {}… (the file was changed or damaged)",
            path.display(),
            &sha[..12],
            e.sha256.get(..12).unwrap_or(&e.sha256)
        );
        let set = EpisodeSet::from_bytes(&bytes, &path.display().to_string())?;
        crate::ensure!(
            set.config_toml == self.manifest.config_toml && set.seed == self.manifest.seed,
            "{}: configuration or seed differ from the manifest's",
            path.display()
        );
        let part = Part {
            start: e.items[0],
            end: e.items[1],
            set,
            rollout_info: Part::info_from_rows(&e.rollout_info),
        };
        check_part(&part, kind).with_context(|| format!("{}", path.display()))?;
        crate::ensure!(
            part.set.episodes.len() as u64 == e.kept,
            "{}: {} kept episodes, the manifest says {}",
            path.display(),
            part.set.episodes.len(),
            e.kept
        );
        Ok(part)
    }
}

/// Checks that `shards` are the complete set of one run (same configuration, seed, variant and
/// shard count; every index exactly once) and returns them in index order.
pub fn check_set(mut shards: Vec<ShardDir>) -> crate::Result<Vec<ShardDir>> {
    crate::ensure!(!shards.is_empty(), "no shard directories given");
    let first = shards[0].clone();
    let m0 = &first.manifest;
    for s in &shards[1..] {
        let m = &s.manifest;
        let what = |k: &str, a: String, b: String| {
            crate::err!(
                "{} and {} are shards of different runs: {k} {a} vs {b}; only shards generated \
                 with the same configuration, seed, variant and shard count can be merged",
                first.dir.display(),
                s.dir.display()
            )
        };
        if m.config_sha256 != m0.config_sha256 {
            return Err(what(
                "config sha256",
                format!("{}…", &m0.config_sha256[..12]),
                format!("{}…", m.config_sha256.get(..12).unwrap_or("")),
            ));
        }
        if m.seed != m0.seed {
            return Err(what("seed", m0.seed.to_string(), m.seed.to_string()));
        }
        if m.variant != m0.variant {
            return Err(what("variant", m0.variant.clone(), m.variant.clone()));
        }
        if m.shard.count != m0.shard.count {
            return Err(what(
                "shard count",
                m0.shard.count.to_string(),
                m.shard.count.to_string(),
            ));
        }
        if m.vfaug_version != m0.vfaug_version {
            return Err(what(
                "vfaug version",
                m0.vfaug_version.clone(),
                m.vfaug_version.clone(),
            ));
        }
    }
    let n = m0.shard.count;
    shards.sort_by_key(|s| s.manifest.shard.index);
    for w in shards.windows(2) {
        if w[0].manifest.shard.index == w[1].manifest.shard.index {
            crate::bail!(
                "shard {} of {n} given twice: {} and {}",
                w[0].manifest.shard.index,
                w[0].dir.display(),
                w[1].dir.display()
            );
        }
    }
    let have: Vec<u64> = shards.iter().map(|s| s.manifest.shard.index).collect();
    let missing: Vec<String> = (0..n)
        .filter(|i| !have.contains(i))
        .map(|i| {
            let last = m0.phases.last().map(|p| (p.phase.clone(), p.planned_items));
            match last {
                Some((name, planned)) => {
                    let (a, b) = slice(planned, ShardSpec { index: i, count: n });
                    format!("shard {i} ({name} items {a}..{b})")
                }
                None => format!("shard {i}"),
            }
        })
        .collect();
    crate::ensure!(
        missing.is_empty(),
        "incomplete set of {n} shards: missing {}; given {}",
        missing.join(", "),
        shards
            .iter()
            .map(|s| format!("{} = shard {}", s.dir.display(), s.manifest.shard.index))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(shards)
}
