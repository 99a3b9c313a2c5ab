//! Reading a dataset back: decoding and checking its structure, its section CRCs, and telling
//! MCAP datasets from episode files.

use crate::Context;
use crate::dataset::cdr::CdrReader;
use crate::dataset::schema::*;
use crate::dataset::writer::*;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;
use vfaug_protocol::episodes::{Episode, EpisodeId, Source};
use vfaug_protocol::layout::{ACTION_DIM, LAYOUT_VERSION, OBS_DIM};

/// A dataset read back from an MCAP file.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// Provenance from the metadata record.
    pub provenance: Provenance,
    /// The metadata record.
    pub metadata: BTreeMap<String, String>,
    /// Episodes in file order.
    pub episodes: Vec<Episode>,
    /// Camera streams by topic (only when read with images), one image per step in file order.
    pub images: BTreeMap<String, ImageStream>,
}

/// The images of one camera topic, concatenated.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageStream {
    /// `rgb8` or `32FC1`.
    pub encoding: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixel bytes of every image, one after another (empty unless images were kept).
    pub data: Vec<u8>,
    /// Images.
    pub count: u64,
}

/// Reads and decodes a dataset written by [`DatasetWriter`], checking its structure (images
/// are checked but not kept).
pub fn read_dataset(path: &Path) -> crate::Result<Dataset> {
    read_dataset_with(path, false)
}

/// [`read_dataset`], keeping the camera images if `keep_images`.
pub fn read_dataset_with(path: &Path, keep_images: bool) -> crate::Result<Dataset> {
    let buf = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    decode_dataset(&buf, keep_images)
        .with_context(|| format!("{} is not a valid vfaug dataset", path.display()))
}

pub(crate) fn decode_dataset(buf: &[u8], keep_images: bool) -> crate::Result<Dataset> {
    crate::ensure!(
        buf.starts_with(MCAP_MAGIC),
        "it does not start with the MCAP magic ({} bytes): not an MCAP file, or corrupted",
        buf.len()
    );
    crate::ensure!(
        buf.len() >= 2 * MCAP_MAGIC.len() && buf.ends_with(MCAP_MAGIC),
        "it does not end with the MCAP footer and magic ({} bytes): the file is truncated \
         (an interrupted write or a partial copy) or damaged at its end",
        buf.len()
    );
    // Before anything is parsed: a damaged chunk can make the mcap reader allocate without
    // bound (a capacity-overflow panic in mcap 0.24) before its chunk CRC is checked.
    check_section_crcs(&mut std::io::Cursor::new(buf))?;
    let summary = mcap::Summary::read(buf)?.context("no summary section")?;
    let mut metadata = BTreeMap::new();
    for idx in &summary.metadata_indexes {
        let m = mcap::read::metadata(buf, idx)?;
        if m.name == "vfaug" {
            metadata = m.metadata;
        }
    }
    crate::ensure!(!metadata.is_empty(), "no `vfaug` metadata record");
    check_versions(&metadata)?;
    let seed = metadata.get("seed").context("no seed")?.parse()?;
    let config_toml = metadata.get("config_toml").cloned().unwrap_or_default();
    let mut episodes: Vec<Episode> = Vec::new();
    let mut expected_len = Vec::new();
    let mut images: BTreeMap<String, ImageStream> = BTreeMap::new();
    let (mut scenes, mut tfs) = (0u64, 0u64);
    for msg in mcap::MessageStream::new(buf)? {
        let msg = msg?;
        let mut r = CdrReader::new(&msg.data)?;
        match msg.channel.topic.as_str() {
            EPISODE_TOPIC => {
                let (ep, len) = episode_header(&mut r, episodes.len())?;
                episodes.push(ep);
                expected_len.push(len);
            }
            STEP_TOPIC => {
                let (e, t, o, a) = step_record(&mut r)?;
                let ep = episodes
                    .get_mut(e)
                    .with_context(|| format!("step of unknown episode {e}"))?;
                crate::ensure!(t == ep.obs.len(), "episode {e}: step {t} out of order");
                ep.obs.push(o);
                ep.actions.push(a);
            }
            SCENE_TOPIC => scenes += 1,
            TF_TOPIC => tfs += 1,
            topic if topic.starts_with(CAMERA_PREFIX) => {
                image_message(&mut r, topic, keep_images, &mut images)?
            }
            other => crate::bail!("unexpected topic {other}"),
        }
    }
    let steps: u64 = episodes.iter().map(|e| e.actions.len() as u64).sum();
    if metadata.get("scene").map(String::as_str) == Some("true") {
        crate::ensure!(
            scenes == steps && tfs == steps,
            "{scenes} scene and {tfs} transform messages for {steps} steps"
        );
    }
    for topic in camera_topics(&metadata) {
        let n = images.get(&topic).map_or(0, |s| s.count);
        crate::ensure!(n == steps, "{topic}: {n} images for {steps} steps");
    }
    for (i, (ep, len)) in episodes.iter().zip(&expected_len).enumerate() {
        crate::ensure!(
            ep.actions.len() == *len,
            "episode {i}: {} steps, its header says {len}",
            ep.actions.len()
        );
    }
    let n: usize = metadata
        .get("episodes")
        .context("no episode count")?
        .parse()?;
    crate::ensure!(
        n == episodes.len(),
        "{} episodes, the metadata says {n}",
        episodes.len()
    );
    Ok(Dataset {
        provenance: Provenance { seed, config_toml },
        metadata,
        episodes,
        images,
    })
}

/// The topics of the camera streams.
pub(crate) const CAMERA_PREFIX: &str = "/vfaug/camera/";

/// The camera topics a dataset's metadata says it holds, one image per step each.
pub(crate) fn camera_topics(metadata: &BTreeMap<String, String>) -> Vec<String> {
    let cameras = metadata.get("cameras").cloned().unwrap_or_default();
    let depth = metadata.get("camera_depth").map(String::as_str) == Some("true");
    let kinds: &[&str] = if depth { &["rgb", "depth"] } else { &["rgb"] };
    cameras
        .split(',')
        .filter(|c| !c.is_empty())
        .flat_map(|cam| {
            kinds
                .iter()
                .map(move |k| format!("{CAMERA_PREFIX}{cam}/{k}"))
        })
        .collect()
}

/// Decodes and checks one camera image message of `topic` and counts it in `images` (its
/// pixels appended if `keep`).
pub(crate) fn image_message(
    r: &mut CdrReader,
    topic: &str,
    keep: bool,
    images: &mut BTreeMap<String, ImageStream>,
) -> crate::Result<()> {
    let _sec = r.u32()?;
    let _nsec = r.u32()?;
    let _frame = r.string()?;
    let (w, h) = (r.u32()?, r.u32()?);
    let encoding = r.string()?;
    let step = r.u32()?;
    let n = r.u32()? as usize;
    let data = r.take(n)?;
    let px = match encoding.as_str() {
        "rgb8" => 3,
        "32FC1" => 4,
        other => crate::bail!("{topic}: unknown image encoding {other:?}"),
    };
    crate::ensure!(
        step == w * px && n == (w * h * px) as usize,
        "{topic}: image {w}×{h} {encoding} with step {step} and {n} bytes"
    );
    if encoding == "32FC1" {
        crate::ensure!(
            data.chunks_exact(4)
                .all(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]).is_finite()),
            "{topic}: non-finite depth"
        );
    }
    let s = images.entry(topic.to_string()).or_insert(ImageStream {
        encoding: encoding.clone(),
        width: w,
        height: h,
        data: Vec::new(),
        count: 0,
    });
    crate::ensure!(
        (s.width, s.height, &s.encoding) == (w, h, &encoding),
        "{topic}: image size or encoding changes"
    );
    s.count += 1;
    if keep {
        s.data.extend_from_slice(data);
    }
    Ok(())
}

/// Refuses a dataset of a version or layout this build does not read, by name.
pub(crate) fn check_versions(metadata: &BTreeMap<String, String>) -> crate::Result<()> {
    let version: u32 = metadata
        .get("dataset_version")
        .context("no dataset_version")?
        .parse()?;
    crate::ensure!(
        version <= DATASET_VERSION,
        "dataset version {version} is newer than this build of vfaug reads \
         ({OLDEST_DATASET_VERSION} to {DATASET_VERSION}); use a newer vfaug"
    );
    crate::ensure!(
        version >= OLDEST_DATASET_VERSION,
        "dataset version {version} is older than this build of vfaug reads \
         ({OLDEST_DATASET_VERSION} to {DATASET_VERSION})"
    );
    // The step records are decoded by this build's layout: a file of another layout has other
    // floats at the same offsets, so it is refused by name rather than misread.
    let layout = metadata.get("layout_version").map_or("?", String::as_str);
    crate::ensure!(
        layout == LAYOUT_VERSION.to_string(),
        "observation/action layout v{layout}, this build of vfaug reads layout \
         v{LAYOUT_VERSION} ({OBS_DIM} observation floats; v2 added `gripper_target`); \
         regenerate the dataset with this build"
    );
    Ok(())
}

/// Decodes an episode header message, expected to be episode `index`; returns the empty
/// episode and the step count its header announces.
pub(crate) fn episode_header(r: &mut CdrReader, index: usize) -> crate::Result<(Episode, usize)> {
    let got = r.u32()? as usize;
    crate::ensure!(got == index, "episode {got} out of order");
    let source = match r.string()?.as_str() {
        "demo" => Source::Demo,
        "field" => Source::Field,
        "rnd" => Source::Rnd,
        other => crate::bail!("episode {index}: unknown source {other:?}"),
    };
    let demo_id = r.u64()?;
    let k = r.u32()?;
    let _seed = r.u64()?;
    let success = r.bool()?;
    let len = r.u32()? as usize;
    let mut init = [0.0; 8];
    r.f32s(&mut init)?;
    let ep = Episode {
        id: EpisodeId { source, demo_id, k },
        success,
        init,
        obs: Vec::with_capacity(len),
        actions: Vec::with_capacity(len),
    };
    Ok((ep, len))
}

/// A step message: episode, step, and its finite observation and action.
pub(crate) type StepRecord = (usize, usize, [f32; OBS_DIM], [f32; ACTION_DIM]);

/// Decodes a step message.
pub(crate) fn step_record(r: &mut CdrReader) -> crate::Result<StepRecord> {
    let e = r.u32()? as usize;
    let t = r.u32()? as usize;
    let mut o = [0.0; OBS_DIM];
    let mut a = [0.0; ACTION_DIM];
    r.f32s(&mut o)?;
    r.f32s(&mut a)?;
    crate::ensure!(
        o.iter().chain(&a).all(|v| v.is_finite()),
        "episode {e} step {t}: non-finite value"
    );
    Ok((e, t, o, a))
}

/// Verifies the CRCs of the data section (in its DataEnd record) and of the summary section (in
/// the footer), which the mcap reader does not: the chunk CRCs it checks cover the messages only,
/// not the message indexes, chunk indexes and statistics that indexed readers (Foxglove) use.
/// Reads a block at a time, so a file is checked without being held in memory
/// ([`super::stream`]) and a buffer through a cursor ([`decode_dataset`]).
pub(crate) fn check_section_crcs<R: Read + Seek>(r: &mut R) -> crate::Result<()> {
    const FOOTER_LEN: u64 = 1 + 8 + 8 + 8 + 4;
    const DATA_END_LEN: u64 = 1 + 8 + 4;
    let len = r.seek(SeekFrom::End(0))?;
    let footer_at = len
        .checked_sub(MCAP_MAGIC.len() as u64 + FOOTER_LEN)
        .context("too short for the MCAP footer")?;
    let footer = read_at(r, footer_at, FOOTER_LEN)?;
    crate::ensure!(footer[0] == 0x02, "no footer record before the end magic");
    let summary_start = u64::from_le_bytes(footer[9..17].try_into()?);
    crate::ensure!(summary_start != 0, "no summary section");
    let at = Some(summary_start)
        .filter(|&s| s <= footer_at)
        .and_then(|s| s.checked_sub(DATA_END_LEN))
        .filter(|&a| a >= MCAP_MAGIC.len() as u64)
        .context("the footer's summary offset is out of range")?;
    let rec = read_at(r, at, DATA_END_LEN)?;
    crate::ensure!(
        rec[0] == 0x0F && rec[1..9] == 4u64.to_le_bytes(),
        "no data end record before the summary"
    );
    let saved = u32::from_le_bytes(rec[9..13].try_into()?);
    if saved != 0 {
        let calculated = crc_of(r, 0, at)?;
        crate::ensure!(
            calculated == saved,
            "data section CRC failed (expected {saved:08X}, got {calculated:08X}): the file is \
             corrupted"
        );
    }
    // The summary CRC covers the summary and its offsets up to the footer's summary_crc field.
    let saved = u32::from_le_bytes(footer[25..29].try_into()?);
    if saved != 0 {
        let calculated = crc_of(r, summary_start, footer_at + 25 - summary_start)?;
        crate::ensure!(
            calculated == saved,
            "summary section CRC failed (expected {saved:08X}, got {calculated:08X}): the file \
             is corrupted"
        );
    }
    Ok(())
}

/// `n` bytes at `from`.
fn read_at<R: Read + Seek>(r: &mut R, from: u64, n: u64) -> crate::Result<Vec<u8>> {
    r.seek(SeekFrom::Start(from))?;
    let mut b = vec![0u8; n as usize];
    r.read_exact(&mut b)?;
    Ok(b)
}

/// The CRC-32 of `n` bytes at `from`, read a block at a time.
fn crc_of<R: Read + Seek>(r: &mut R, from: u64, n: u64) -> crate::Result<u32> {
    r.seek(SeekFrom::Start(from))?;
    let mut h = crc32fast::Hasher::new();
    let mut buf = vec![0u8; (1 << 20).min(n as usize)];
    let mut left = n;
    while left > 0 {
        let k = left.min(buf.len() as u64) as usize;
        r.read_exact(&mut buf[..k])?;
        h.update(&buf[..k]);
        left -= k as u64;
    }
    Ok(h.finalize())
}

/// Episodes of a dataset (MCAP) or a demo file (`.vfe` episode file), told apart by magic bytes.
pub fn load_episodes(path: &Path) -> crate::Result<Vec<Episode>> {
    let magic = file_magic(path)?;
    if &magic == MCAP_MAGIC {
        Ok(read_dataset(path)?.episodes)
    } else if &magic == b"VFAUGEPS" {
        Ok(vfaug_protocol::episodes::EpisodeSet::read(path)?.episodes)
    } else {
        crate::bail!(
            "{}: neither a vfaug dataset (an MCAP file from `vfaug generate`/`augment`, which \
             starts with the MCAP magic) nor an episode file (from `vfaug demos`, which starts \
             with VFAUGEPS)",
            path.display()
        )
    }
}

pub(crate) const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// The first 8 bytes of `path` (zero-filled if it is shorter): the MCAP magic, or `VFAUGEPS` of
/// an episode file.
pub(crate) fn file_magic(path: &Path) -> crate::Result<[u8; 8]> {
    let mut magic = [0u8; 8];
    let f = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    f.take(8)
        .read(&mut magic)
        .with_context(|| format!("reading {}", path.display()))?;
    Ok(magic)
}
