//! What the exports share: the element names of the flat vectors, the control period, and the
//! output directory written under a temporary name and renamed into place when complete.

use crate::Context;
use std::path::{Path, PathBuf};
use vfaug_protocol::layout::Field;
use vfaug_protocol::{Action, Observation};

/// Little-endian bytes of a slice of numbers (`le_bytes(&v, f32::to_le_bytes)`), as an array's
/// data.
pub fn le_bytes<T: Copy, const N: usize>(v: &[T], to: fn(T) -> [u8; N]) -> Vec<u8> {
    v.iter().flat_map(|x| to(*x)).collect()
}

/// One camera stream of an episode, as the exports name it.
#[derive(Debug, Clone, Copy)]
pub struct CameraStream<'a> {
    /// The camera: `scene` or `wrist`.
    pub camera: &'a str,
    /// Depth (float32 metres) rather than RGB (uint8).
    pub depth: bool,
    /// Its topic, `/vfaug/camera/<camera>/<rgb|depth>`.
    pub topic: &'a str,
    /// The episode's images on it.
    pub images: &'a crate::dataset::mcap::ImageStream,
}

/// The camera streams of an episode in the exports' key order: the scene camera first, then
/// by name, RGB before depth.
pub fn camera_streams(
    images: &crate::dataset::stream::EpisodeImages,
) -> crate::Result<Vec<CameraStream<'_>>> {
    let prefix = crate::dataset::reader::CAMERA_PREFIX;
    let mut out = Vec::new();
    for (topic, img) in images {
        let mut parts = topic.trim_start_matches(prefix).split('/');
        let (Some(camera), Some(kind)) = (parts.next(), parts.next()) else {
            crate::bail!("camera topic {topic} is not {prefix}<camera>/<kind>");
        };
        out.push(CameraStream {
            camera,
            depth: kind == "depth",
            topic,
            images: img,
        });
    }
    out.sort_by_key(|c| (c.camera != "scene", c.camera, c.depth));
    Ok(out)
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
