//! Episode files: executed episodes (observation–action sequences) with their provenance.
//!
//! The demonstration file of `vfaug demos` and the dataset file of `vfaug generate`/`augment`
//! share this format: a simple versioned little-endian binary, checksummed with SHA-256, written
//! to a temporary name and renamed when complete. Layout:
//!
//! ```text
//! magic "VFAUGEPS" | format version u32 | layout version u32 | obs dim u32 | action dim u32
//! config length u32 | config TOML bytes | run seed u64
//! attempted u32 | rejected count u32 | rejected: (source u8, demo id u64, k u32, reason u8)*
//! episode count u32 | episodes: (source u8 | demo id u64 | k u32 | success u8 | init [f32; 8] |
//!                     steps u32 | obs [f32; steps × obs dim] | actions [f32; steps × action dim])*
//! SHA-256 of everything above (32 bytes)
//! ```
//!
//! No timing goes into the file: the same seed gives the same bytes.

use crate::layout::{ACTION_DIM, LAYOUT_VERSION, OBS_DIM};
use sha2::{Digest, Sha256};
use std::io::Write;
use std::path::Path;

const MAGIC: &[u8; 8] = b"VFAUGEPS";
/// Version of this file format.
pub const FORMAT_VERSION: u32 = 1;

/// Why an episode file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeFileError {
    /// I/O on the named file failed.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: String,
        /// The error (in the message, not a `source`: `{:#}` would print it twice).
        error: std::io::Error,
    },
    /// The content is not a valid demonstration file.
    #[error("{path}: not a valid vfaug episode file: {reason}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
}

/// Why an attempted episode was not kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum FailReason {
    /// The planner found no feasible trajectory.
    Plan = 0,
    /// The episode executed in physics did not lift the cube.
    Execution = 1,
}

impl FailReason {
    fn from_u8(x: u8) -> Option<Self> {
        match x {
            0 => Some(Self::Plan),
            1 => Some(Self::Execution),
            _ => None,
        }
    }
}

/// Where an episode comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u8)]
pub enum Source {
    /// A planned demonstration from the home pose.
    Demo = 0,
    /// A velocity-field rollout from a perturbed start around a demonstration.
    Field = 1,
    /// A planned demonstration from a random start (the "rnd" baseline).
    Rnd = 2,
}

impl Source {
    fn from_u8(x: u8) -> Option<Self> {
        match x {
            0 => Some(Self::Demo),
            1 => Some(Self::Field),
            2 => Some(Self::Rnd),
            _ => None,
        }
    }

    /// Lower-case name used in summaries and exports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Demo => "demo",
            Self::Field => "field",
            Self::Rnd => "rnd",
        }
    }
}

/// Identifies an attempted episode: source, demonstration id and rollout index k.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct EpisodeId {
    /// Where it comes from.
    pub source: Source,
    /// The demonstration (for field rollouts: the one it recovers to).
    pub demo_id: u64,
    /// Rollout index around the demonstration (0 for demonstrations).
    pub k: u32,
}

/// The start of an episode in flat form: ee position (3), ee yaw, gripper opening, cube x, y, yaw.
pub type InitArray = [f32; 8];

/// One executed episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// Source, demonstration id and k (its random stream derives from these and the run seed).
    pub id: EpisodeId,
    /// The executed episode lifted the cube.
    pub success: bool,
    /// The initial state.
    pub init: InitArray,
    /// Observation before each control step.
    pub obs: Vec<[f32; OBS_DIM]>,
    /// Action applied at each control step.
    pub actions: Vec<[f32; ACTION_DIM]>,
}

/// A set of episodes and their provenance.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSet {
    /// The configuration they were generated with (TOML).
    pub config_toml: String,
    /// Run seed.
    pub seed: u64,
    /// Episodes attempted.
    pub attempted: u32,
    /// Attempted episodes not kept, with the reason.
    pub rejected: Vec<(EpisodeId, FailReason)>,
    /// The kept episodes, in canonical order (source, demo id, k).
    pub episodes: Vec<Episode>,
}

fn put_id(b: &mut Vec<u8>, id: &EpisodeId) {
    b.push(id.source as u8);
    b.extend_from_slice(&id.demo_id.to_le_bytes());
    b.extend_from_slice(&id.k.to_le_bytes());
}

impl EpisodeSet {
    /// Transitions (control steps) in all episodes.
    pub fn transitions(&self) -> usize {
        self.episodes.iter().map(|e| e.actions.len()).sum()
    }

    /// Encodes the set, checksum included.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(MAGIC);
        for v in [
            FORMAT_VERSION,
            LAYOUT_VERSION,
            OBS_DIM as u32,
            ACTION_DIM as u32,
        ] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&(self.config_toml.len() as u32).to_le_bytes());
        b.extend_from_slice(self.config_toml.as_bytes());
        b.extend_from_slice(&self.seed.to_le_bytes());
        b.extend_from_slice(&self.attempted.to_le_bytes());
        b.extend_from_slice(&(self.rejected.len() as u32).to_le_bytes());
        for (id, r) in &self.rejected {
            put_id(&mut b, id);
            b.push(*r as u8);
        }
        b.extend_from_slice(&(self.episodes.len() as u32).to_le_bytes());
        for d in &self.episodes {
            put_id(&mut b, &d.id);
            b.push(d.success as u8);
            for v in d.init {
                b.extend_from_slice(&v.to_le_bytes());
            }
            b.extend_from_slice(&(d.obs.len() as u32).to_le_bytes());
            for o in &d.obs {
                o.iter().for_each(|v| b.extend_from_slice(&v.to_le_bytes()));
            }
            for a in &d.actions {
                a.iter().for_each(|v| b.extend_from_slice(&v.to_le_bytes()));
            }
        }
        let digest = Sha256::digest(&b);
        b.extend_from_slice(&digest);
        b
    }

    /// Decodes and verifies a set; `path` names the source in errors.
    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Self, EpisodeFileError> {
        let bad = |reason: String| EpisodeFileError::Invalid {
            path: path.to_string(),
            reason,
        };
        if bytes.len() < MAGIC.len() + 32 {
            return Err(bad(format!(
                "only {} bytes, too short for the VFAUGEPS header and checksum (truncated?)",
                bytes.len()
            )));
        }
        if &bytes[..8] != MAGIC {
            return Err(bad(
                "missing the VFAUGEPS header (corrupted, or another kind of file)".into(),
            ));
        }
        let (body, sum) = bytes.split_at(bytes.len() - 32);
        if Sha256::digest(body).as_slice() != sum {
            return Err(bad(format!(
                "SHA-256 checksum mismatch over its {} bytes: the file is truncated or corrupted",
                bytes.len()
            )));
        }
        let mut r = Reader {
            b: body,
            at: 8,
            path,
        };
        let version = r.u32()?;
        if version != FORMAT_VERSION {
            return Err(bad(format!(
                "format version {version}, this build reads {FORMAT_VERSION}"
            )));
        }
        let (layout, od, ad) = (r.u32()?, r.u32()?, r.u32()?);
        if layout != LAYOUT_VERSION || od as usize != OBS_DIM || ad as usize != ACTION_DIM {
            return Err(bad(format!(
                "layout v{layout} ({od} obs, {ad} action floats), this build has \
                 v{LAYOUT_VERSION} ({OBS_DIM}, {ACTION_DIM})"
            )));
        }
        let n = r.u32()? as usize;
        let config_toml = String::from_utf8(r.take(n)?.to_vec())
            .map_err(|_| bad("config text is not UTF-8".into()))?;
        let seed = r.u64()?;
        let attempted = r.u32()?;
        let n_rejected = r.u32()? as usize;
        let mut rejected = Vec::with_capacity(n_rejected.min(1 << 20));
        for _ in 0..n_rejected {
            let id = r.id()?;
            let x = r.u8()?;
            let reason =
                FailReason::from_u8(x).ok_or_else(|| bad(format!("unknown failure reason {x}")))?;
            rejected.push((id, reason));
        }
        let n_episodes = r.u32()? as usize;
        let mut episodes = Vec::with_capacity(n_episodes.min(1 << 16));
        for _ in 0..n_episodes {
            let id = r.id()?;
            let success = r.u8()? != 0;
            let mut init = [0.0; 8];
            for v in &mut init {
                *v = r.f32()?;
            }
            let steps = r.u32()? as usize;
            let mut obs = Vec::with_capacity(steps.min(1 << 20));
            for _ in 0..steps {
                let mut o = [0.0; OBS_DIM];
                for v in &mut o {
                    *v = r.f32()?;
                }
                obs.push(o);
            }
            let mut actions = Vec::with_capacity(steps.min(1 << 20));
            for _ in 0..steps {
                let mut a = [0.0; ACTION_DIM];
                for v in &mut a {
                    *v = r.f32()?;
                }
                actions.push(a);
            }
            episodes.push(Episode {
                id,
                success,
                init,
                obs,
                actions,
            });
        }
        if r.at != body.len() {
            return Err(bad(format!(
                "{} unexpected bytes after the last episode",
                body.len() - r.at
            )));
        }
        Ok(Self {
            config_toml,
            seed,
            attempted,
            rejected,
            episodes,
        })
    }

    /// Writes the set to `path` atomically (temporary name, then rename).
    pub fn write(&self, path: &Path) -> Result<(), EpisodeFileError> {
        write_atomic(path, &self.to_bytes())
    }

    /// Reads and verifies a set from `path`.
    pub fn read(path: &Path) -> Result<Self, EpisodeFileError> {
        let bytes = std::fs::read(path).map_err(|error| EpisodeFileError::Io {
            path: path.display().to_string(),
            error,
        })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }
}

/// The temporary name a file (or directory) `path` is written under before the rename into
/// place: hidden, beside it, tagged with this process's id. Temporaries of the same target left
/// by processes that are gone (a SIGKILLed run) are removed first, so a re-run leaves none behind.
pub fn temp_path(path: &Path) -> std::path::PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    remove_dead_temps(path, &name);
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Removes `.<name>.<pid>.tmp` beside `path` for every `pid` that is no longer running.
fn remove_dead_temps(path: &Path, name: &str) {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    let head = format!(".{name}.");
    for e in rd.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        if file.starts_with(&head) && is_dead_temp(&file) {
            remove_path(&e.path());
        }
    }
}

/// Whether `file` is a temporary `.<name>.<pid>.tmp` of a process that is no longer running.
fn is_dead_temp(file: &str) -> bool {
    let Some(pid) = file
        .strip_prefix('.')
        .and_then(|r| r.strip_suffix(".tmp"))
        .and_then(|r| r.rsplit_once('.'))
        .and_then(|(_, p)| p.parse::<u32>().ok())
    else {
        return false;
    };
    pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists()
}

fn remove_path(p: &Path) {
    let _ = if p.is_dir() {
        std::fs::remove_dir_all(p)
    } else {
        std::fs::remove_file(p)
    };
}

/// Every temporary of a dead process ([`temp_path`]'s `.<name>.<pid>.tmp`) in `dir` and the
/// folders below it (not inside the temporaries themselves), for `vfaug clean`.
pub fn dead_temps_in(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in rd.flatten() {
        let p = e.path();
        if is_dead_temp(&e.file_name().to_string_lossy()) {
            out.push(p);
        } else if e.file_type().is_ok_and(|t| t.is_dir()) {
            out.extend(dead_temps_in(&p));
        }
    }
    out
}

/// Removes what [`dead_temps_in`] lists.
pub fn remove_dead_temps_in(dir: &Path) -> Vec<std::path::PathBuf> {
    let found = dead_temps_in(dir);
    for p in &found {
        remove_path(p);
    }
    found
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename, so a
/// reader never sees a partial file and a failed write leaves any old file intact.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), EpisodeFileError> {
    let io = |error| EpisodeFileError::Io {
        path: path.display().to_string(),
        error,
    };
    let tmp = temp_path(path);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
    path: &'a str,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], EpisodeFileError> {
        if self.at + n > self.b.len() {
            return Err(EpisodeFileError::Invalid {
                path: self.path.to_string(),
                reason: format!("ends early at byte {}", self.at),
            });
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn arr<const N: usize>(&mut self) -> Result<[u8; N], EpisodeFileError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }
    fn u8(&mut self) -> Result<u8, EpisodeFileError> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, EpisodeFileError> {
        Ok(u32::from_le_bytes(self.arr()?))
    }
    fn u64(&mut self) -> Result<u64, EpisodeFileError> {
        Ok(u64::from_le_bytes(self.arr()?))
    }
    fn f32(&mut self) -> Result<f32, EpisodeFileError> {
        Ok(f32::from_le_bytes(self.arr()?))
    }
    fn id(&mut self) -> Result<EpisodeId, EpisodeFileError> {
        let x = self.u8()?;
        let source = Source::from_u8(x).ok_or_else(|| EpisodeFileError::Invalid {
            path: self.path.to_string(),
            reason: format!("unknown episode source {x} at byte {}", self.at - 1),
        })?;
        Ok(EpisodeId {
            source,
            demo_id: self.u64()?,
            k: self.u32()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(source: Source, demo_id: u64, k: u32) -> EpisodeId {
        EpisodeId { source, demo_id, k }
    }

    fn sample() -> EpisodeSet {
        EpisodeSet {
            config_toml: "[run]\nseed = 3\n".into(),
            seed: 3,
            attempted: 3,
            rejected: vec![(id(Source::Field, 1, 2), FailReason::Execution)],
            episodes: vec![
                Episode {
                    id: id(Source::Rnd, 0, 0),
                    success: true,
                    init: [0.1; 8],
                    obs: vec![[0.5; OBS_DIM]; 3],
                    actions: vec![[0.25; ACTION_DIM]; 3],
                },
                Episode {
                    id: id(Source::Field, 2, 1),
                    success: true,
                    init: [0.2; 8],
                    obs: vec![[1.5; OBS_DIM]; 2],
                    actions: vec![[-0.25; ACTION_DIM]; 2],
                },
            ],
        }
    }

    #[test]
    fn round_trip() {
        let s = sample();
        let b = s.to_bytes();
        assert_eq!(EpisodeSet::from_bytes(&b, "t").expect("decodes"), s);
    }

    #[test]
    fn truncated_and_corrupted_files_are_rejected() {
        let b = sample().to_bytes();
        let short = &b[..b.len() - 10];
        let e = EpisodeSet::from_bytes(short, "short.bin").expect_err("truncated");
        assert!(e.to_string().contains("short.bin"), "{e}");
        let mut flipped = b.clone();
        flipped[40] ^= 1;
        let e = EpisodeSet::from_bytes(&flipped, "x").expect_err("corrupted");
        assert!(e.to_string().contains("checksum"), "{e}");
        let e = EpisodeSet::from_bytes(b"hello world, not a demo file at all!!!!!", "y")
            .expect_err("garbage");
        assert!(e.to_string().contains("header"), "{e}");
    }
}
