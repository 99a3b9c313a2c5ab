//! The demonstration file: executed demos (observation–action sequences) with their provenance.
//!
//! A simple versioned little-endian binary format, checksummed with SHA-256, written to a
//! temporary name and renamed when complete. Layout:
//!
//! ```text
//! magic "VFAUGDEM" | format version u32 | layout version u32 | obs dim u32 | action dim u32
//! config length u32 | config TOML bytes | run seed u64 | random start u8
//! planned u32 | failed count u32 | failed: (id u64, reason u8)*
//! demo count u32 | demos: (id u64 | success u8 | init [f32; 8] | steps u32 |
//!                          obs [f32; steps × obs dim] | actions [f32; steps × action dim])*
//! SHA-256 of everything above (32 bytes)
//! ```
//!
//! No timing goes into the file: the same seed gives the same bytes.

use crate::layout::{ACTION_DIM, LAYOUT_VERSION, OBS_DIM};
use sha2::{Digest, Sha256};
use std::io::Write;
use std::path::Path;

const MAGIC: &[u8; 8] = b"VFAUGDEM";
/// Version of this file format.
pub const DEMO_FORMAT_VERSION: u32 = 1;

/// Why a demonstration file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum DemoFileError {
    /// I/O on the named file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// The content is not a valid demonstration file.
    #[error("{path}: not a valid vfaug demo file: {reason}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
}

/// Why a planned demonstration was not kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum FailReason {
    /// The planner found no feasible trajectory.
    Plan = 0,
    /// The trajectory executed in physics did not lift the cube.
    Execution = 1,
}

/// The start of an episode in flat form: ee position (3), ee yaw, gripper opening, cube x, y, yaw.
pub type InitArray = [f32; 8];

/// One executed demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoRecord {
    /// Demo id (its random stream is (run seed, id)).
    pub id: u64,
    /// The executed episode lifted the cube.
    pub success: bool,
    /// The initial state.
    pub init: InitArray,
    /// Observation before each control step.
    pub obs: Vec<[f32; OBS_DIM]>,
    /// Action applied at each control step.
    pub actions: Vec<[f32; ACTION_DIM]>,
}

/// A set of demonstrations and their provenance.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoSet {
    /// The configuration they were generated with (TOML).
    pub config_toml: String,
    /// Run seed.
    pub seed: u64,
    /// Starts sampled uniformly in the workspace (the "rnd" baseline) instead of the home pose.
    pub random_start: bool,
    /// Demonstrations planned.
    pub planned: u32,
    /// Planned demonstrations not kept, with the reason.
    pub failed: Vec<(u64, FailReason)>,
    /// The kept (successful) demonstrations, in id order.
    pub demos: Vec<DemoRecord>,
}

impl DemoSet {
    /// Encodes the set, checksum included.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(MAGIC);
        for v in [
            DEMO_FORMAT_VERSION,
            LAYOUT_VERSION,
            OBS_DIM as u32,
            ACTION_DIM as u32,
        ] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&(self.config_toml.len() as u32).to_le_bytes());
        b.extend_from_slice(self.config_toml.as_bytes());
        b.extend_from_slice(&self.seed.to_le_bytes());
        b.push(self.random_start as u8);
        b.extend_from_slice(&self.planned.to_le_bytes());
        b.extend_from_slice(&(self.failed.len() as u32).to_le_bytes());
        for (id, r) in &self.failed {
            b.extend_from_slice(&id.to_le_bytes());
            b.push(*r as u8);
        }
        b.extend_from_slice(&(self.demos.len() as u32).to_le_bytes());
        for d in &self.demos {
            b.extend_from_slice(&d.id.to_le_bytes());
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
    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Self, DemoFileError> {
        let bad = |reason: String| DemoFileError::Invalid {
            path: path.to_string(),
            reason,
        };
        if bytes.len() < MAGIC.len() + 32 || &bytes[..8] != MAGIC {
            return Err(bad("missing the VFAUGDEM header".into()));
        }
        let (body, sum) = bytes.split_at(bytes.len() - 32);
        if Sha256::digest(body).as_slice() != sum {
            return Err(bad("checksum mismatch (truncated or corrupted)".into()));
        }
        let mut r = Reader {
            b: body,
            at: 8,
            path,
        };
        let version = r.u32()?;
        if version != DEMO_FORMAT_VERSION {
            return Err(bad(format!(
                "format version {version}, this build reads {DEMO_FORMAT_VERSION}"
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
        let random_start = r.u8()? != 0;
        let planned = r.u32()?;
        let n_failed = r.u32()? as usize;
        let mut failed = Vec::with_capacity(n_failed.min(1 << 20));
        for _ in 0..n_failed {
            let id = r.u64()?;
            let reason = match r.u8()? {
                0 => FailReason::Plan,
                1 => FailReason::Execution,
                x => return Err(bad(format!("unknown failure reason {x}"))),
            };
            failed.push((id, reason));
        }
        let n_demos = r.u32()? as usize;
        let mut demos = Vec::with_capacity(n_demos.min(1 << 16));
        for _ in 0..n_demos {
            let id = r.u64()?;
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
            demos.push(DemoRecord {
                id,
                success,
                init,
                obs,
                actions,
            });
        }
        if r.at != body.len() {
            return Err(bad(format!(
                "{} unexpected bytes after the last demo",
                body.len() - r.at
            )));
        }
        Ok(Self {
            config_toml,
            seed,
            random_start,
            planned,
            failed,
            demos,
        })
    }

    /// Writes the set to `path` atomically (temporary name, then rename).
    pub fn write(&self, path: &Path) -> Result<(), DemoFileError> {
        write_atomic(path, &self.to_bytes())
    }

    /// Reads and verifies a set from `path`.
    pub fn read(path: &Path) -> Result<Self, DemoFileError> {
        let bytes = std::fs::read(path).map_err(|source| DemoFileError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename, so a
/// reader never sees a partial file and a failed write leaves any old file intact.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DemoFileError> {
    let io = |source| DemoFileError::Io {
        path: path.display().to_string(),
        source,
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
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
    fn take(&mut self, n: usize) -> Result<&'a [u8], DemoFileError> {
        if self.at + n > self.b.len() {
            return Err(DemoFileError::Invalid {
                path: self.path.to_string(),
                reason: format!("ends early at byte {}", self.at),
            });
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn arr<const N: usize>(&mut self) -> Result<[u8; N], DemoFileError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }
    fn u8(&mut self) -> Result<u8, DemoFileError> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, DemoFileError> {
        Ok(u32::from_le_bytes(self.arr()?))
    }
    fn u64(&mut self) -> Result<u64, DemoFileError> {
        Ok(u64::from_le_bytes(self.arr()?))
    }
    fn f32(&mut self) -> Result<f32, DemoFileError> {
        Ok(f32::from_le_bytes(self.arr()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> DemoSet {
        DemoSet {
            config_toml: "[run]\nseed = 3\n".into(),
            seed: 3,
            random_start: true,
            planned: 3,
            failed: vec![(1, FailReason::Execution)],
            demos: vec![
                DemoRecord {
                    id: 0,
                    success: true,
                    init: [0.1; 8],
                    obs: vec![[0.5; OBS_DIM]; 3],
                    actions: vec![[0.25; ACTION_DIM]; 3],
                },
                DemoRecord {
                    id: 2,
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
        assert_eq!(DemoSet::from_bytes(&b, "t").expect("decodes"), s);
    }

    #[test]
    fn truncated_and_corrupted_files_are_rejected() {
        let b = sample().to_bytes();
        let short = &b[..b.len() - 10];
        let e = DemoSet::from_bytes(short, "short.bin").expect_err("truncated");
        assert!(e.to_string().contains("short.bin"), "{e}");
        let mut flipped = b.clone();
        flipped[40] ^= 1;
        let e = DemoSet::from_bytes(&flipped, "x").expect_err("corrupted");
        assert!(e.to_string().contains("checksum"), "{e}");
        let e = DemoSet::from_bytes(b"hello world, not a demo file at all!!!!!", "y")
            .expect_err("garbage");
        assert!(e.to_string().contains("header"), "{e}");
    }
}
