//! Diffusion Policy's replay buffer: a zarr v2 group that zarr-python 2.x (the version the
//! Diffusion Policy repository pins) opens with `zarr.open(path, "r")`.
//!
//! ```text
//! .zgroup  .zattrs (vfaug metadata)
//! data/state            float32 (frames, 16)  the flat observation
//! data/action           float32 (frames, 5)
//! data/<obs field>      float32 (frames, n)   ee_pos, ee_yaw_cos_sin, gripper_opening, …
//! data/camera_<c>_rgb   uint8   (frames, h, w, 3)  when the dataset has cameras (c: scene,
//! data/camera_<c>_depth float32 (frames, h, w)     wrist); depth in metres
//! meta/episode_ends     int64   (episodes,)   exclusive end frame of each episode
//! meta/episode_source   uint8   (episodes,)   0 demo, 1 field, 2 rnd
//! meta/episode_demo_id  int64   (episodes,)
//! meta/episode_k        int64   (episodes,)
//! ```
//!
//! Arrays are chunked along time only (about 1 MiB a chunk; edge chunks padded to full size as
//! zarr v2 requires) and compressed with numcodecs' `zlib` codec, which every zarr 2 install
//! decodes without Blosc. zarr v2 is small enough to write directly: per array a `.zarray` JSON
//! and one file per chunk named by its chunk index (`3.0`).

use super::table::{
    OutDir, action_names, camera_streams, control_dt_ns, le_bytes, observation_names,
};
use crate::Context;
use crate::dataset::stream::{DatasetStream, StreamSummary};
use serde_json::json;
use std::io::Write;
use vfaug_protocol::Observation;
use vfaug_protocol::layout::{ACTION_DIM, OBS_DIM};

/// Uncompressed bytes per chunk we aim for.
const CHUNK_BYTES: usize = 1 << 20;
/// zlib level: 1 is most of the gain at a fraction of the time.
const ZLIB_LEVEL: u32 = 1;

/// A numeric element type of an array.
#[derive(Debug, Clone, Copy)]
pub enum Dtype {
    /// `<f4`
    F32,
    /// `<i8`
    I64,
    /// `|u1`
    U8,
}

impl Dtype {
    fn code(self) -> &'static str {
        match self {
            Self::F32 => "<f4",
            Self::I64 => "<i8",
            Self::U8 => "|u1",
        }
    }
    fn size(self) -> usize {
        match self {
            Self::F32 => 4,
            Self::I64 => 8,
            Self::U8 => 1,
        }
    }
}

/// Rows per chunk of an array of `rows` rows of `row_bytes` bytes (about [`CHUNK_BYTES`]).
fn chunk_rows(rows: usize, row_bytes: usize) -> usize {
    (CHUNK_BYTES / row_bytes.max(1)).clamp(1, rows.max(1))
}

/// Writes the `.zarray` of `rel` for `shape` chunked by `rows` along time.
fn write_meta(
    out: &OutDir,
    rel: &str,
    shape: &[usize],
    dtype: Dtype,
    rows: usize,
) -> crate::Result<()> {
    let mut chunks = shape.to_vec();
    chunks[0] = rows;
    let meta = json!({
        "zarr_format": 2,
        "shape": shape,
        "chunks": chunks,
        "dtype": dtype.code(),
        "compressor": {"id": "zlib", "level": ZLIB_LEVEL},
        "fill_value": 0,
        "order": "C",
        "filters": null,
    });
    out.write(
        &format!("{rel}/.zarray"),
        serde_json::to_string_pretty(&meta)?.as_bytes(),
    )
}

/// Compresses chunk `i` of `rel` (`part`, padded to `chunk_bytes`) and writes it.
fn write_chunk(
    out: &OutDir,
    rel: &str,
    suffix: &str,
    i: usize,
    part: &[u8],
    chunk_bytes: usize,
) -> crate::Result<()> {
    let mut e = flate2::write::ZlibEncoder::new(
        Vec::with_capacity(part.len() / 2),
        flate2::Compression::new(ZLIB_LEVEL),
    );
    e.write_all(part)?;
    // Edge chunks are stored at full chunk size in zarr v2, padded with the fill value.
    e.write_all(&vec![0u8; chunk_bytes - part.len()])?;
    let z = e.finish().with_context(|| format!("compressing {rel}"))?;
    out.write(&format!("{rel}/{i}{suffix}"), &z)
}

/// Writes one array `rel` (e.g. `data/state`) of `shape` from row-major little-endian `bytes`.
pub fn write_array(
    out: &OutDir,
    rel: &str,
    shape: &[usize],
    dtype: Dtype,
    bytes: &[u8],
) -> crate::Result<()> {
    let row_elems: usize = shape[1..].iter().product();
    let row_bytes = row_elems * dtype.size();
    crate::ensure!(
        bytes.len() == shape[0] * row_bytes,
        "{rel}: {} bytes for shape {shape:?}",
        bytes.len()
    );
    let rows = chunk_rows(shape[0], row_bytes);
    write_meta(out, rel, shape, dtype, rows)?;
    let suffix: String = shape[1..].iter().map(|_| ".0").collect();
    let chunk_bytes = rows * row_bytes;
    for (i, part) in bytes.chunks(chunk_bytes).enumerate() {
        write_chunk(out, rel, &suffix, i, part, chunk_bytes)?;
    }
    Ok(())
}

/// An array of `rows` rows written a chunk at a time as rows arrive (the row count is known up
/// front from the dataset's metadata), so memory is one chunk, not the array.
struct StreamedArray {
    rel: String,
    suffix: String,
    row_bytes: usize,
    rows: usize,
    chunk_rows: usize,
    buf: Vec<u8>,
    written: usize,
    next_chunk: usize,
}

impl StreamedArray {
    /// A float32 `[rows, width]` array.
    fn floats(out: &OutDir, rel: &str, rows: usize, width: usize) -> crate::Result<Self> {
        Self::create(out, rel, &[rows, width], Dtype::F32)
    }

    fn create(out: &OutDir, rel: &str, shape: &[usize], dtype: Dtype) -> crate::Result<Self> {
        let row_bytes = shape[1..].iter().product::<usize>() * dtype.size();
        let chunk_rows = chunk_rows(shape[0], row_bytes);
        write_meta(out, rel, shape, dtype, chunk_rows)?;
        Ok(Self {
            rel: rel.to_string(),
            suffix: shape[1..].iter().map(|_| ".0").collect(),
            row_bytes,
            rows: shape[0],
            chunk_rows,
            buf: Vec::with_capacity(chunk_rows * row_bytes),
            written: 0,
            next_chunk: 0,
        })
    }

    /// Appends one row of float32 values.
    fn push(&mut self, out: &OutDir, row: &[f32]) -> crate::Result<()> {
        self.push_row(out, row.len() * 4, |b| {
            b.extend(row.iter().flat_map(|x| x.to_le_bytes()))
        })
    }

    /// Appends one row of little-endian element bytes.
    fn push_bytes(&mut self, out: &OutDir, row: &[u8]) -> crate::Result<()> {
        self.push_row(out, row.len(), |b| b.extend_from_slice(row))
    }

    /// A chunk is whole rows, so a row always fits in the one being filled.
    fn push_row(
        &mut self,
        out: &OutDir,
        len: usize,
        extend: impl FnOnce(&mut Vec<u8>),
    ) -> crate::Result<()> {
        crate::ensure!(
            len == self.row_bytes,
            "{}: a row of {len} bytes, the array's are {}",
            self.rel,
            self.row_bytes
        );
        crate::ensure!(
            self.written < self.rows,
            "{}: more rows than the metadata's {}",
            self.rel,
            self.rows
        );
        extend(&mut self.buf);
        self.written += 1;
        if self.buf.len() == self.chunk_rows * self.row_bytes {
            self.flush(out)?;
        }
        Ok(())
    }

    fn flush(&mut self, out: &OutDir) -> crate::Result<()> {
        if !self.buf.is_empty() {
            let full = self.chunk_rows * self.row_bytes;
            write_chunk(
                out,
                &self.rel,
                &self.suffix,
                self.next_chunk,
                &self.buf,
                full,
            )?;
            self.next_chunk += 1;
            self.buf.clear();
        }
        Ok(())
    }

    fn finish(mut self, out: &OutDir) -> crate::Result<()> {
        crate::ensure!(
            self.written == self.rows,
            "{}: {} rows, the metadata says {}",
            self.rel,
            self.written,
            self.rows
        );
        self.flush(out)
    }
}

fn group(out: &OutDir, rel: &str, attrs: Option<serde_json::Value>) -> crate::Result<()> {
    let prefix = if rel.is_empty() {
        String::new()
    } else {
        format!("{rel}/")
    };
    out.write(&format!("{prefix}.zgroup"), br#"{"zarr_format": 2}"#)?;
    if let Some(a) = attrs {
        out.write(
            &format!("{prefix}.zattrs"),
            serde_json::to_string_pretty(&a)?.as_bytes(),
        )?;
    }
    Ok(())
}

fn root_attrs(m: &std::collections::BTreeMap<String, String>, fps: u32) -> serde_json::Value {
    json!({
        "vfaug": {
            "dataset_version": m.get("dataset_version"),
            "layout_version": m.get("layout_version"),
            "seed": m.get("seed"),
            "config_sha256": m.get("config_sha256"),
            "fps": fps,
            "observation_names": observation_names(),
            "action_names": action_names(),
        }
    })
}

/// The episode arrays of `meta/`.
fn write_episode_meta(out: &OutDir, rows: &[(usize, &str, u64, u32)]) -> crate::Result<()> {
    let e = rows.len();
    let ends: Vec<i64> = rows.iter().map(|r| r.0 as i64).collect();
    write_array(
        out,
        "meta/episode_ends",
        &[e],
        Dtype::I64,
        &le_bytes(&ends, i64::to_le_bytes),
    )?;
    let src: Vec<u8> = rows
        .iter()
        .map(|r| match r.1 {
            "demo" => 0,
            "field" => 1,
            _ => 2,
        })
        .collect();
    write_array(out, "meta/episode_source", &[e], Dtype::U8, &src)?;
    let ids: Vec<i64> = rows.iter().map(|r| r.2 as i64).collect();
    write_array(
        out,
        "meta/episode_demo_id",
        &[e],
        Dtype::I64,
        &le_bytes(&ids, i64::to_le_bytes),
    )?;
    let ks: Vec<i64> = rows.iter().map(|r| r.3 as i64).collect();
    write_array(
        out,
        "meta/episode_k",
        &[e],
        Dtype::I64,
        &le_bytes(&ks, i64::to_le_bytes),
    )
}

/// Writes the replay buffer of the dataset at `dataset` into `out`, streaming it an episode at a
/// time: memory is a chunk per array, flat in the dataset's size.
pub fn write(dataset: &DatasetStream, out: &OutDir) -> crate::Result<StreamSummary> {
    let m = dataset.metadata();
    let n: usize = m
        .get("transitions")
        .context("no transition count in the metadata")?
        .parse()
        .context("transitions")?;
    let dt_ns = control_dt_ns(m)?;
    group(
        out,
        "",
        Some(root_attrs(m, (1e9 / dt_ns as f64).round() as u32)),
    )?;
    group(out, "data", None)?;
    group(out, "meta", None)?;
    let mut state = StreamedArray::floats(out, "data/state", n, OBS_DIM)?;
    let mut action = StreamedArray::floats(out, "data/action", n, ACTION_DIM)?;
    let mut fields = Observation::FIELDS
        .iter()
        .map(|&(name, off, len)| {
            Ok((
                StreamedArray::floats(out, &format!("data/{name}"), n, len)?,
                off,
                len,
            ))
        })
        .collect::<crate::Result<Vec<_>>>()?;
    // The camera arrays, created when the first episode shows their image size; scene camera
    // first, RGB before depth.
    let mut cameras: Vec<(String, StreamedArray)> = Vec::new();
    let mut rows = Vec::new();
    let mut end = 0usize;
    let s = dataset.for_each_episode_with_images(|_, ep, images| {
        crate::util::signal::check()?;
        for (o, a) in ep.obs.iter().zip(&ep.actions) {
            state.push(out, o)?;
            action.push(out, a)?;
            for (arr, off, len) in &mut fields {
                arr.push(out, &o[*off..*off + *len])?;
            }
        }
        if cameras.is_empty() && !images.is_empty() {
            cameras = camera_arrays(out, images, n)?;
        }
        for (topic, arr) in &mut cameras {
            let img = images
                .get(topic)
                .with_context(|| format!("no images on {topic} in an episode"))?;
            for frame in img.data.chunks_exact(arr.row_bytes) {
                arr.push_bytes(out, frame)?;
            }
        }
        end += ep.actions.len();
        rows.push((end, ep.id.source.name(), ep.id.demo_id, ep.id.k));
        Ok(())
    })?;
    state.finish(out)?;
    action.finish(out)?;
    for (arr, _, _) in fields {
        arr.finish(out)?;
    }
    for (_, arr) in cameras {
        arr.finish(out)?;
    }
    write_episode_meta(out, &rows)?;
    Ok(s)
}

/// The zarr arrays of an episode's camera streams, in the export's key order.
fn camera_arrays(
    out: &OutDir,
    images: &crate::dataset::stream::EpisodeImages,
    frames: usize,
) -> crate::Result<Vec<(String, StreamedArray)>> {
    camera_streams(images)?
        .into_iter()
        .map(|c| {
            let (h, w) = (c.images.height as usize, c.images.width as usize);
            let arr = if c.depth {
                let key = format!("data/camera_{}_depth", c.camera);
                StreamedArray::create(out, &key, &[frames, h, w], Dtype::F32)?
            } else {
                let key = format!("data/camera_{}_rgb", c.camera);
                StreamedArray::create(out, &key, &[frames, h, w, 3], Dtype::U8)?
            };
            Ok((c.topic.to_string(), arr))
        })
        .collect()
}
