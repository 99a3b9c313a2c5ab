//! A dataset flattened for the exports: one table of frames (observations, actions, episode and
//! frame indices, camera columns), the element names of the flat vectors, and the output
//! directory written under a temporary name and renamed into place when complete.

use crate::Context;
use crate::dataset::mcap::Dataset;
use std::path::{Path, PathBuf};
use vfaug_protocol::layout::{ACTION_DIM, Field, OBS_DIM};
use vfaug_protocol::{Action, Observation};

/// The dataset flattened over time: every episode's steps one after another.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Observations, `frames × OBS_DIM`, row-major.
    pub state: Vec<f32>,
    /// Actions, `frames × ACTION_DIM`, row-major.
    pub action: Vec<f32>,
    /// Per episode: source name, demo id, k, first frame, frame count.
    pub episodes: Vec<EpisodeRow>,
    /// Control period (s).
    pub dt: f64,
    /// Metadata of the source dataset (seed, config hash, versions).
    pub metadata: std::collections::BTreeMap<String, String>,
    /// Camera streams, one image per frame (empty when the dataset has no cameras).
    pub cameras: Vec<CameraColumn>,
}

/// One camera stream of a [`Table`].
#[derive(Debug, Clone, PartialEq)]
pub struct CameraColumn {
    /// Camera name: "scene" or "wrist".
    pub camera: String,
    /// Depth (float32 metres) rather than RGB (uint8).
    pub depth: bool,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Pixel bytes of every frame in order (RGB: h × w × 3 u8; depth: h × w little-endian f32).
    pub data: Vec<u8>,
}

impl CameraColumn {
    /// Bytes of one frame.
    pub fn frame_bytes(&self) -> usize {
        (self.width * self.height) as usize * if self.depth { 4 } else { 3 }
    }
}

/// One episode of a [`Table`].
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRow {
    /// "demo", "field" or "rnd".
    pub source: &'static str,
    /// The demonstration id.
    pub demo_id: u64,
    /// Rollout index around the demonstration.
    pub k: u32,
    /// Index of its first frame in the table.
    pub from: usize,
    /// Number of frames.
    pub len: usize,
}

impl Table {
    /// Flattens a dataset read back from MCAP.
    pub fn of(d: &Dataset) -> crate::Result<Self> {
        let dt_ns = control_dt_ns(&d.metadata)?;
        let n: usize = d.episodes.iter().map(|e| e.actions.len()).sum();
        let mut t = Self {
            state: Vec::with_capacity(n * OBS_DIM),
            action: Vec::with_capacity(n * ACTION_DIM),
            episodes: Vec::with_capacity(d.episodes.len()),
            dt: dt_ns as f64 * 1e-9,
            metadata: d.metadata.clone(),
            cameras: Vec::new(),
        };
        for (topic, img) in &d.images {
            // /vfaug/camera/<camera>/<rgb|depth>
            let mut parts = topic.trim_start_matches("/vfaug/camera/").split('/');
            let (Some(camera), Some(kind)) = (parts.next(), parts.next()) else {
                crate::bail!("camera topic {topic} is not /vfaug/camera/<camera>/<kind>");
            };
            let col = CameraColumn {
                camera: camera.to_string(),
                depth: kind == "depth",
                width: img.width,
                height: img.height,
                data: img.data.clone(),
            };
            crate::ensure!(
                col.data.len() == n * col.frame_bytes(),
                "{topic}: {} image bytes for {n} frames",
                col.data.len()
            );
            t.cameras.push(col);
        }
        // Scene camera first, RGB before depth: the order of the exported keys.
        t.cameras
            .sort_by_key(|c| (c.camera != "scene", c.camera.clone(), c.depth));
        for e in &d.episodes {
            t.episodes.push(EpisodeRow {
                source: e.id.source.name(),
                demo_id: e.id.demo_id,
                k: e.id.k,
                from: t.frames(),
                len: e.actions.len(),
            });
            e.obs.iter().for_each(|o| t.state.extend_from_slice(o));
            e.actions.iter().for_each(|a| t.action.extend_from_slice(a));
        }
        Ok(t)
    }

    /// Frames (transitions) in all.
    pub fn frames(&self) -> usize {
        self.action.len() / ACTION_DIM
    }

    /// Frames per second of the control loop (LeRobot's `fps`).
    pub fn fps(&self) -> u32 {
        (1.0 / self.dt).round() as u32
    }
}

/// The control period (ns) a dataset's metadata records.
pub fn control_dt_ns(metadata: &std::collections::BTreeMap<String, String>) -> crate::Result<u64> {
    let dt_ns: u64 = metadata
        .get("control_dt_ns")
        .context("no control_dt_ns in the metadata")?
        .parse()
        .context("control_dt_ns")?;
    crate::ensure!(dt_ns > 0, "control_dt_ns is 0");
    Ok(dt_ns)
}

/// Names of the elements of a flat vector: `ee_pos.x`, …, `gripper_opening`, `cube_quat.w`.
pub fn element_names(fields: &[Field]) -> Vec<String> {
    let mut out = Vec::new();
    for (name, _, len) in fields {
        let axes: &[&str] = match len {
            1 => &[""],
            2 => &["cos", "sin"],
            3 => &["x", "y", "z"],
            4 => &["x", "y", "z", "w"],
            _ => &[],
        };
        if axes.len() == *len {
            for a in axes {
                out.push(if a.is_empty() {
                    name.to_string()
                } else {
                    format!("{name}.{a}")
                });
            }
        } else {
            out.extend((0..*len).map(|i| format!("{name}.{i}")));
        }
    }
    out
}

/// Observation element names.
pub fn observation_names() -> Vec<String> {
    element_names(&Observation::FIELDS)
}

/// Action element names.
pub fn action_names() -> Vec<String> {
    element_names(&Action::FIELDS)
}

/// An output under construction: a hidden temporary directory (or file) beside the target,
/// renamed into place by [`OutDir::finish`] and removed if dropped before.
#[derive(Debug)]
pub struct OutDir {
    tmp: PathBuf,
    target: PathBuf,
    force: bool,
    done: bool,
}

impl OutDir {
    /// Refuses an existing `target` unless `force`; creates the temporary directory.
    pub fn create(target: &Path, force: bool) -> crate::Result<Self> {
        let out = Self::prepare(target, force, "directory")?;
        std::fs::create_dir_all(&out.tmp)
            .with_context(|| format!("creating {}", out.tmp.display()))?;
        Ok(out)
    }

    /// [`Self::create`] for a single file: [`Self::path`] is where to write it (not created).
    pub fn create_file(target: &Path, force: bool) -> crate::Result<Self> {
        Self::prepare(target, force, "file")
    }

    fn prepare(target: &Path, force: bool, kind: &str) -> crate::Result<Self> {
        target
            .file_name()
            .with_context(|| format!("the output {kind} needs a name"))?;
        // An existing target without --force, a parent that is a file, an unwritable parent.
        crate::util::output::check_writable(target, force)?;
        let tmp = vfaug_protocol::episodes::temp_path(target);
        remove_any(&tmp);
        Ok(Self {
            tmp,
            target: target.to_path_buf(),
            force,
            done: false,
        })
    }

    /// The temporary directory (or file) to write into.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Creates the parent directories of `rel` inside the temporary directory; returns its path.
    pub fn file(&self, rel: &str) -> crate::Result<PathBuf> {
        let p = self.tmp.join(rel);
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
        Ok(p)
    }

    /// Writes a whole file inside the temporary directory.
    pub fn write(&self, rel: &str, bytes: &[u8]) -> crate::Result<()> {
        let p = self.file(rel)?;
        std::fs::write(&p, bytes).with_context(|| format!("writing {}", p.display()))
    }

    /// Moves the finished directory into place (replacing an old one only with `force`).
    pub fn finish(mut self) -> crate::Result<()> {
        if self.target.exists() {
            crate::ensure!(
                self.force,
                "{} appeared while exporting; pass --force to replace it",
                self.target.display()
            );
            let old = self.tmp.with_extension("old");
            std::fs::rename(&self.target, &old)
                .with_context(|| format!("moving the old {} aside", self.target.display()))?;
            let r = std::fs::rename(&self.tmp, &self.target);
            if r.is_err() {
                let _ = std::fs::rename(&old, &self.target);
            }
            r.with_context(|| format!("renaming into {}", self.target.display()))?;
            remove_any(&old);
        } else {
            std::fs::rename(&self.tmp, &self.target)
                .with_context(|| format!("renaming into {}", self.target.display()))?;
        }
        self.done = true;
        Ok(())
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if !self.done {
            remove_any(&self.tmp);
        }
    }
}

/// Removes a directory tree or a file, if there is one.
fn remove_any(p: &Path) {
    let _ = if p.is_dir() {
        std::fs::remove_dir_all(p)
    } else {
        std::fs::remove_file(p)
    };
}
