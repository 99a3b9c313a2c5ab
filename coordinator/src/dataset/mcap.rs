//! The MCAP dataset: a streaming writer (episodes in canonical order, written as they are
//! merged, so memory does not grow with the dataset) and a reader that decodes it back.
//!
//! Layout (see docs/dataset.md): ros2msg schemas with CDR (little-endian) messages, so Python's
//! `mcap` + `mcap-ros2-support` and Foxglove decode them without a converter.
//!
//! * `/vfaug/episode` (`vfaug_msgs/msg/Episode`): one message per episode, at its first step —
//!   index, source (demo/field/rnd), demo id, k, seed, success, length, initial state.
//! * `/vfaug/step` (`vfaug_msgs/msg/Step`): one message per control step — episode index, step,
//!   the named observation fields and the action fields.
//! * Metadata record `vfaug`: format and layout versions, seed, configuration (TOML) and its
//!   SHA-256, field names, counts by source.
//!
//! Time base: simulated time. Episodes follow each other on one clock, 50 ms a control step with
//! a 1 s gap between episodes, so Foxglove plays them one after another.

use crate::dataset::foxglove;
use anyhow::Context;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use vfaug_protocol::episodes::{Episode, EpisodeId, Source};
use vfaug_protocol::layout::{ACTION_DIM, LAYOUT_VERSION, OBS_DIM};
use vfaug_protocol::{Action, CameraConfig, Config, Observation, TaskConfig};
use vfaug_worker::render::{self, CameraId};

/// Version of the MCAP dataset layout: 2 added the scene, frame transforms and cameras.
pub const DATASET_VERSION: u32 = 2;
/// Oldest dataset version this build reads (version 1 files are version 2 without the scene).
pub const OLDEST_DATASET_VERSION: u32 = 1;
/// Topic of the per-episode messages.
pub const EPISODE_TOPIC: &str = "/vfaug/episode";
/// Topic of the per-step messages.
pub const STEP_TOPIC: &str = "/vfaug/step";
/// Topic of the 3D scene (`foxglove_msgs/msg/SceneUpdate`), one message per step.
pub const SCENE_TOPIC: &str = "/vfaug/scene";
/// Topic of the frame transforms (`foxglove_msgs/msg/FrameTransforms`), one message per step.
pub const TF_TOPIC: &str = "/tf";

/// Topic of a camera stream: `/vfaug/camera/<scene|wrist>/<rgb|depth>`.
pub fn camera_topic(id: CameraId, kind: &str) -> String {
    format!("/vfaug/camera/{}/{kind}", id.name())
}

/// Frame id of a camera's images.
pub fn camera_frame(id: CameraId) -> String {
    format!("camera_{}", id.name())
}
const GAP_NS: u64 = 1_000_000_000;

fn ros2_type(len: usize) -> String {
    if len == 1 {
        "float32".into()
    } else {
        format!("float32[{len}]")
    }
}

/// The ros2msg definition of `vfaug_msgs/msg/Step`, generated from the layouts.
pub fn step_schema() -> String {
    let mut s = String::from(
        "# One control step of an episode: the observation before it and the action taken.\n\
         uint32 episode\nuint32 step\nvfaug_msgs/Observation observation\nvfaug_msgs/Action action\n",
    );
    s.push_str(
        "================================================================================\n",
    );
    s.push_str("MSG: vfaug_msgs/Observation\n");
    for (name, _, len) in Observation::FIELDS {
        s.push_str(&format!("{} {name}\n", ros2_type(len)));
    }
    s.push_str(
        "================================================================================\n",
    );
    s.push_str("MSG: vfaug_msgs/Action\n");
    for (name, _, len) in Action::FIELDS {
        s.push_str(&format!("{} {name}\n", ros2_type(len)));
    }
    s
}

/// The ros2msg definition of `vfaug_msgs/msg/Episode`.
pub const EPISODE_SCHEMA: &str = "# One episode's metadata.\n\
uint32 index\n\
string source\n\
uint64 demo_id\n\
uint32 k\n\
uint64 seed\n\
bool success\n\
uint32 length\n\
# ee position (3), ee yaw, gripper opening, cube x, y, yaw at the start\n\
float32[8] init\n";

/// A little-endian CDR encoder (alignment relative to the end of the 4-byte encapsulation).
#[derive(Debug)]
pub(crate) struct Cdr(pub(crate) Vec<u8>);

impl Cdr {
    pub(crate) fn new() -> Self {
        Self(vec![0x00, 0x01, 0x00, 0x00])
    }
    fn align(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    pub(crate) fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn i32(&mut self, v: i32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn u64(&mut self, v: u64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn f32s(&mut self, v: &[f32]) {
        self.align(4);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    pub(crate) fn f64s(&mut self, v: &[f64]) {
        self.align(8);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    pub(crate) fn bool(&mut self, v: bool) {
        self.0.push(v as u8);
    }
    pub(crate) fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
}

/// A CDR decoder matching [`Cdr`].
struct CdrReader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> CdrReader<'a> {
    fn new(b: &'a [u8]) -> anyhow::Result<Self> {
        anyhow::ensure!(
            b.len() >= 4 && b[..2] == [0x00, 0x01],
            "not a little-endian CDR message"
        );
        Ok(Self { b, at: 4 })
    }
    fn align(&mut self, n: usize) {
        while !(self.at - 4).is_multiple_of(n) {
            self.at += 1;
        }
    }
    fn take(&mut self, n: usize) -> anyhow::Result<&'a [u8]> {
        anyhow::ensure!(self.at + n <= self.b.len(), "message ends early");
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn u32(&mut self) -> anyhow::Result<u32> {
        self.align(4);
        Ok(u32::from_le_bytes(self.take(4)?.try_into()?))
    }
    fn u64(&mut self) -> anyhow::Result<u64> {
        self.align(8);
        Ok(u64::from_le_bytes(self.take(8)?.try_into()?))
    }
    fn f32s(&mut self, out: &mut [f32]) -> anyhow::Result<()> {
        self.align(4);
        for v in out.iter_mut() {
            *v = f32::from_le_bytes(self.take(4)?.try_into()?);
        }
        Ok(())
    }
    fn bool(&mut self) -> anyhow::Result<bool> {
        Ok(self.take(1)?[0] != 0)
    }
    fn string(&mut self) -> anyhow::Result<String> {
        let n = self.u32()? as usize;
        anyhow::ensure!(n >= 1, "string without terminator");
        let s = self.take(n)?;
        Ok(String::from_utf8(s[..n - 1].to_vec())?)
    }
}

/// Provenance stored in the dataset's metadata record.
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// Run seed.
    pub seed: u64,
    /// The configuration (TOML).
    pub config_toml: String,
}

/// Counts of a written dataset.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DatasetCounts {
    /// Episodes by source: demo, field, rnd.
    pub by_source: [u64; 3],
    /// Control steps (transitions) in all.
    pub transitions: u64,
}

impl DatasetCounts {
    /// Episodes in all.
    pub fn episodes(&self) -> u64 {
        self.by_source.iter().sum()
    }
}

/// Streams episodes into an MCAP file under a temporary name; `finish` renames it into place.
pub struct DatasetWriter {
    /// `None` once finished; dropping an unfinished writer removes the temporary file.
    w: Option<Writer<BufWriter<File>>>,
    tmp: PathBuf,
    path: PathBuf,
    episode_ch: u16,
    step_ch: u16,
    seq: u32,
    clock_ns: u64,
    dt_ns: u64,
    /// The sampling strategy of the field rollouts (`field.strategy`).
    strategy: &'static str,
    prov: Provenance,
    counts: DatasetCounts,
    task: TaskConfig,
    /// Channels of the scene and the frame transforms, when the scene is recorded.
    scene: Option<(u16, u16)>,
    cameras: CameraConfig,
    /// Per camera: its id, RGB channel, depth channel.
    camera_ch: Vec<(CameraId, u16, Option<u16>)>,
}

impl std::fmt::Debug for DatasetWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DatasetWriter")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

fn source_name(s: Source) -> &'static str {
    s.name()
}

impl DatasetWriter {
    /// Starts a dataset at `path` (written as a hidden temporary file beside it), recording
    /// what `cfg.dataset` asks for (scene, cameras) with the geometry of `cfg.task`.
    pub fn create(path: &Path, prov: Provenance, cfg: &Config) -> anyhow::Result<Self> {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "dataset.mcap".into());
        let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        // Read access too: the summary is reordered in place at the end.
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)
            .with_context(|| format!("creating {}", tmp.display()))?;
        let opts = WriteOptions::new()
            .compression(Some(Compression::Lz4))
            .profile("vfaug")
            .library(format!("vfaug {}", env!("CARGO_PKG_VERSION")));
        let mut w = Writer::with_options(BufWriter::new(file), opts)?;
        let step_schema =
            w.add_schema("vfaug_msgs/msg/Step", "ros2msg", step_schema().as_bytes())?;
        let ep_schema = w.add_schema(
            "vfaug_msgs/msg/Episode",
            "ros2msg",
            EPISODE_SCHEMA.as_bytes(),
        )?;
        let none = BTreeMap::new();
        let episode_ch = w.add_channel(ep_schema, EPISODE_TOPIC, "cdr", &none)?;
        let step_ch = w.add_channel(step_schema, STEP_TOPIC, "cdr", &none)?;
        let scene = if cfg.dataset.scene {
            let su = w.add_schema(
                foxglove::SCENE_UPDATE,
                "ros2msg",
                foxglove::scene_update_schema().as_bytes(),
            )?;
            let tf = w.add_schema(
                foxglove::FRAME_TRANSFORMS,
                "ros2msg",
                foxglove::frame_transforms_schema().as_bytes(),
            )?;
            Some((
                w.add_channel(su, SCENE_TOPIC, "cdr", &none)?,
                w.add_channel(tf, TF_TOPIC, "cdr", &none)?,
            ))
        } else {
            None
        };
        let mut camera_ch = Vec::new();
        if cfg.dataset.cameras.enabled {
            let img = w.add_schema(
                foxglove::RAW_IMAGE,
                "ros2msg",
                foxglove::raw_image_schema().as_bytes(),
            )?;
            for id in CameraId::ALL {
                let rgb = w.add_channel(img, &camera_topic(id, "rgb"), "cdr", &none)?;
                let depth = if cfg.dataset.cameras.depth {
                    Some(w.add_channel(img, &camera_topic(id, "depth"), "cdr", &none)?)
                } else {
                    None
                };
                camera_ch.push((id, rgb, depth));
            }
        }
        Ok(Self {
            w: Some(w),
            tmp,
            path: path.to_path_buf(),
            episode_ch,
            step_ch,
            seq: 0,
            clock_ns: 0,
            dt_ns: (cfg.task.control_dt() as f64 * 1e9).round() as u64,
            strategy: cfg.field.strategy.name(),
            prov,
            counts: DatasetCounts::default(),
            task: cfg.task.clone(),
            scene,
            cameras: cfg.dataset.cameras.clone(),
            camera_ch,
        })
    }

    fn msg(&mut self, channel: u16, t: u64, data: &[u8]) -> anyhow::Result<()> {
        let header = MessageHeader {
            channel_id: channel,
            sequence: self.seq,
            log_time: t,
            publish_time: t,
        };
        self.seq = self.seq.wrapping_add(1);
        self.w
            .as_mut()
            .context("the dataset writer is finished")?
            .write_to_known_channel(&header, data)
            .with_context(|| format!("writing the dataset {}", self.path.display()))?;
        Ok(())
    }

    /// Appends one episode (call in canonical order).
    pub fn write(&mut self, ep: &Episode) -> anyhow::Result<()> {
        let index = self.counts.episodes() as u32;
        let t0 = self.clock_ns;
        let mut c = Cdr::new();
        c.u32(index);
        c.string(source_name(ep.id.source));
        c.u64(ep.id.demo_id);
        c.u32(ep.id.k);
        c.u64(self.prov.seed);
        c.bool(ep.success);
        c.u32(ep.actions.len() as u32);
        c.f32s(&ep.init);
        self.msg(self.episode_ch, t0, &c.0)?;
        for (t, (o, a)) in ep.obs.iter().zip(&ep.actions).enumerate() {
            let mut c = Cdr::new();
            c.u32(index);
            c.u32(t as u32);
            c.f32s(o);
            c.f32s(a);
            let ts = t0 + t as u64 * self.dt_ns;
            self.msg(self.step_ch, ts, &c.0)?;
            let obs = Observation::from_array(o);
            if let Some((scene_ch, tf_ch)) = self.scene {
                let boxes = vfaug_worker::scene::boxes(&self.task, &obs);
                self.msg(scene_ch, ts, &foxglove::scene_update(ts, &boxes))?;
                self.msg(tf_ch, ts, &foxglove::frame_transforms(ts, &obs))?;
            }
            for i in 0..self.camera_ch.len() {
                let (id, rgb_ch, depth_ch) = self.camera_ch[i];
                let c = &self.cameras;
                let f = render::render_camera(&self.task, &obs, id, c.width, c.height, c.depth);
                let frame_id = camera_frame(id);
                self.msg(rgb_ch, ts, &foxglove::raw_rgb(ts, &frame_id, &f))?;
                if let Some(d) = depth_ch {
                    self.msg(d, ts, &foxglove::raw_depth(ts, &frame_id, &f))?;
                }
            }
        }
        self.clock_ns = t0 + ep.actions.len() as u64 * self.dt_ns + GAP_NS;
        self.counts.by_source[ep.id.source as usize] += 1;
        self.counts.transitions += ep.actions.len() as u64;
        Ok(())
    }

    /// Counts so far.
    pub fn counts(&self) -> &DatasetCounts {
        &self.counts
    }

    /// Writes the metadata record and the summary, then renames the file into place.
    pub fn finish(mut self) -> anyhow::Result<DatasetCounts> {
        let mut m = BTreeMap::new();
        let c = &self.counts;
        let fields = |f: &[(&str, usize, usize)]| {
            f.iter()
                .map(|(n, _, l)| format!("{n}:{l}"))
                .collect::<Vec<_>>()
                .join(",")
        };
        for (k, v) in [
            ("dataset_version", DATASET_VERSION.to_string()),
            ("layout_version", LAYOUT_VERSION.to_string()),
            ("seed", self.prov.seed.to_string()),
            ("config_toml", self.prov.config_toml.clone()),
            (
                "config_sha256",
                crate::util::output::sha256_hex(self.prov.config_toml.as_bytes()),
            ),
            ("observation_fields", fields(&Observation::FIELDS)),
            ("action_fields", fields(&Action::FIELDS)),
            ("episodes", c.episodes().to_string()),
            ("episodes_demo", c.by_source[0].to_string()),
            ("episodes_field", c.by_source[1].to_string()),
            ("episodes_rnd", c.by_source[2].to_string()),
            ("transitions", c.transitions.to_string()),
            ("control_dt_ns", self.dt_ns.to_string()),
            ("sampling_strategy", self.strategy.to_string()),
            ("scene", self.scene.is_some().to_string()),
            (
                "cameras",
                self.camera_ch
                    .iter()
                    .map(|c| c.0.name())
                    .collect::<Vec<_>>()
                    .join(","),
            ),
            ("camera_width", self.cameras.width.to_string()),
            ("camera_height", self.cameras.height.to_string()),
            ("camera_depth", self.cameras.depth.to_string()),
        ] {
            m.insert(k.to_string(), v);
        }
        let w = self.w.take().context("the dataset writer is finished")?;
        // From here on `Drop` no longer sees a writer: remove the temporary on any failure here
        // (a full disk fails in the summary or the flush), so no partial file remains.
        let r = self.finish_file(w, m);
        if r.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        r.with_context(|| format!("writing the dataset {}", self.path.display()))?;
        Ok(self.counts.clone())
    }

    fn finish_file(
        &self,
        mut w: Writer<BufWriter<File>>,
        metadata: BTreeMap<String, String>,
    ) -> anyhow::Result<()> {
        w.write_metadata(&Metadata {
            name: "vfaug".into(),
            metadata,
        })?;
        w.finish()?;
        let file = w
            .into_inner()
            .into_inner()
            .map_err(|e| anyhow::Error::new(e.into_error()).context("flushing"))?;
        canonicalize_summary(&file).context("ordering the summary")?;
        file.sync_all().context("syncing")?;
        std::fs::rename(&self.tmp, &self.path)
            .with_context(|| format!("renaming {} into place", self.tmp.display()))?;
        Ok(())
    }
}

impl Drop for DatasetWriter {
    fn drop(&mut self) {
        // Unfinished (an error or an interrupt): nothing may remain, not even the temporary.
        if self.w.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Sorts the schema and channel records of the summary section by id and fixes the footer CRC.
///
/// mcap 0.24 writes the summary's repeated schemas and channels in `HashMap` order, which changes
/// from run to run; readers need them (Python's `mcap` looks channels up in the summary), so
/// instead of leaving them out we put them in id order. Records only move within their group,
/// so every offset stays valid; only the summary CRC changes.
fn canonicalize_summary(file: &File) -> anyhow::Result<()> {
    use std::os::unix::fs::FileExt;
    const FOOTER_LEN: u64 = 1 + 8 + 8 + 8 + 4;
    const MAGIC_LEN: u64 = 8;
    let len = file.metadata()?.len();
    anyhow::ensure!(len > FOOTER_LEN + MAGIC_LEN, "file too short");
    let footer_at = len - MAGIC_LEN - FOOTER_LEN;
    let mut footer = [0u8; FOOTER_LEN as usize];
    file.read_exact_at(&mut footer, footer_at)?;
    anyhow::ensure!(footer[0] == 0x02, "no footer record");
    let u64_at = |b: &[u8], o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap_or([0; 8]));
    let summary_start = u64_at(&footer, 9);
    let offsets_start = u64_at(&footer, 17);
    if summary_start == 0 || offsets_start == 0 {
        return Ok(());
    }
    let mut tail = vec![0u8; (footer_at - summary_start) as usize];
    file.read_exact_at(&mut tail, summary_start)?;
    // Summary offset records: opcode 0x0E, length, group opcode u8, group start u64, length u64.
    let mut groups = Vec::new();
    let mut at = (offsets_start - summary_start) as usize;
    while at + 9 <= tail.len() {
        let op = tail[at];
        let rec_len = u64_at(&tail, at + 1) as usize;
        let body = at + 9;
        anyhow::ensure!(
            body + rec_len <= tail.len(),
            "summary offset runs past the footer"
        );
        if op == 0x0E && rec_len >= 17 {
            groups.push((tail[body], u64_at(&tail, body + 1), u64_at(&tail, body + 9)));
        }
        at = body + rec_len;
    }
    for (op, start, glen) in groups {
        if op != 0x03 && op != 0x04 {
            continue;
        }
        let (s, e) = (
            (start - summary_start) as usize,
            (start - summary_start + glen) as usize,
        );
        anyhow::ensure!(e <= tail.len(), "summary group out of range");
        let mut recs: Vec<(u16, Vec<u8>)> = Vec::new();
        let mut p = s;
        while p < e {
            let rec_len = u64_at(&tail, p + 1) as usize;
            let end = p + 9 + rec_len;
            anyhow::ensure!(end <= e && rec_len >= 2, "malformed summary record");
            let id = u16::from_le_bytes([tail[p + 9], tail[p + 10]]);
            recs.push((id, tail[p..end].to_vec()));
            p = end;
        }
        recs.sort_by_key(|r| r.0);
        let sorted: Vec<u8> = recs.into_iter().flat_map(|r| r.1).collect();
        tail[s..e].copy_from_slice(&sorted);
    }
    // The CRC covers the summary, the offsets and the footer up to its summary_offset_start.
    let mut h = crc32fast::Hasher::new();
    h.update(&tail);
    h.update(&footer[..25]);
    footer[25..29].copy_from_slice(&h.finalize().to_le_bytes());
    file.write_all_at(&tail, summary_start)?;
    file.write_all_at(&footer, footer_at)?;
    Ok(())
}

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
pub fn read_dataset(path: &Path) -> anyhow::Result<Dataset> {
    read_dataset_with(path, false)
}

/// [`read_dataset`], keeping the camera images if `keep_images`.
pub fn read_dataset_with(path: &Path, keep_images: bool) -> anyhow::Result<Dataset> {
    let buf = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    decode_dataset(&buf, keep_images)
        .with_context(|| format!("{} is not a valid vfaug dataset", path.display()))
}

fn decode_dataset(buf: &[u8], keep_images: bool) -> anyhow::Result<Dataset> {
    anyhow::ensure!(
        buf.starts_with(MCAP_MAGIC),
        "it does not start with the MCAP magic ({} bytes): not an MCAP file, or corrupted",
        buf.len()
    );
    anyhow::ensure!(
        buf.len() >= 2 * MCAP_MAGIC.len() && buf.ends_with(MCAP_MAGIC),
        "it does not end with the MCAP footer and magic ({} bytes): the file is truncated \
         (an interrupted write or a partial copy) or damaged at its end",
        buf.len()
    );
    // Before anything is parsed: a damaged chunk can make the mcap reader allocate without
    // bound (a capacity-overflow panic in mcap 0.24) before its chunk CRC is checked.
    check_section_crcs(buf)?;
    let summary = mcap::Summary::read(buf)?.context("no summary section")?;
    let mut metadata = BTreeMap::new();
    for idx in &summary.metadata_indexes {
        let m = mcap::read::metadata(buf, idx)?;
        if m.name == "vfaug" {
            metadata = m.metadata;
        }
    }
    anyhow::ensure!(!metadata.is_empty(), "no `vfaug` metadata record");
    let version: u32 = metadata
        .get("dataset_version")
        .context("no dataset_version")?
        .parse()?;
    anyhow::ensure!(
        version <= DATASET_VERSION,
        "dataset version {version} is newer than this build of vfaug reads \
         ({OLDEST_DATASET_VERSION} to {DATASET_VERSION}); use a newer vfaug"
    );
    anyhow::ensure!(
        version >= OLDEST_DATASET_VERSION,
        "dataset version {version} is older than this build of vfaug reads \
         ({OLDEST_DATASET_VERSION} to {DATASET_VERSION})"
    );
    // The step records are decoded by this build's layout: a file of another layout has other
    // floats at the same offsets, so it is refused by name rather than misread.
    let layout = metadata.get("layout_version").map_or("?", String::as_str);
    anyhow::ensure!(
        layout == LAYOUT_VERSION.to_string(),
        "observation/action layout v{layout}, this build of vfaug reads layout \
         v{LAYOUT_VERSION} ({OBS_DIM} observation floats; v2 added `gripper_target`); \
         regenerate the dataset with this build"
    );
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
                let index = r.u32()? as usize;
                anyhow::ensure!(index == episodes.len(), "episode {index} out of order");
                let source = match r.string()?.as_str() {
                    "demo" => Source::Demo,
                    "field" => Source::Field,
                    "rnd" => Source::Rnd,
                    other => anyhow::bail!("episode {index}: unknown source {other:?}"),
                };
                let demo_id = r.u64()?;
                let k = r.u32()?;
                let _seed = r.u64()?;
                let success = r.bool()?;
                let len = r.u32()? as usize;
                let mut init = [0.0; 8];
                r.f32s(&mut init)?;
                episodes.push(Episode {
                    id: EpisodeId { source, demo_id, k },
                    success,
                    init,
                    obs: Vec::with_capacity(len),
                    actions: Vec::with_capacity(len),
                });
                expected_len.push(len);
            }
            STEP_TOPIC => {
                let e = r.u32()? as usize;
                let t = r.u32()? as usize;
                let ep = episodes
                    .get_mut(e)
                    .with_context(|| format!("step of unknown episode {e}"))?;
                anyhow::ensure!(t == ep.obs.len(), "episode {e}: step {t} out of order");
                let mut o = [0.0; OBS_DIM];
                let mut a = [0.0; ACTION_DIM];
                r.f32s(&mut o)?;
                r.f32s(&mut a)?;
                anyhow::ensure!(
                    o.iter().chain(&a).all(|v| v.is_finite()),
                    "episode {e} step {t}: non-finite value"
                );
                ep.obs.push(o);
                ep.actions.push(a);
            }
            SCENE_TOPIC => scenes += 1,
            TF_TOPIC => tfs += 1,
            topic if topic.starts_with("/vfaug/camera/") => {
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
                    other => anyhow::bail!("{topic}: unknown image encoding {other:?}"),
                };
                anyhow::ensure!(
                    step == w * px && n == (w * h * px) as usize,
                    "{topic}: image {w}×{h} {encoding} with step {step} and {n} bytes"
                );
                if encoding == "32FC1" {
                    anyhow::ensure!(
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
                anyhow::ensure!(
                    (s.width, s.height, &s.encoding) == (w, h, &encoding),
                    "{topic}: image size or encoding changes"
                );
                s.count += 1;
                if keep_images {
                    s.data.extend_from_slice(data);
                }
            }
            other => anyhow::bail!("unexpected topic {other}"),
        }
    }
    let steps: u64 = episodes.iter().map(|e| e.actions.len() as u64).sum();
    if metadata.get("scene").map(String::as_str) == Some("true") {
        anyhow::ensure!(
            scenes == steps && tfs == steps,
            "{scenes} scene and {tfs} transform messages for {steps} steps"
        );
    }
    let cameras = metadata.get("cameras").cloned().unwrap_or_default();
    let depth = metadata.get("camera_depth").map(String::as_str) == Some("true");
    for cam in cameras.split(',').filter(|c| !c.is_empty()) {
        for kind in if depth {
            &["rgb", "depth"][..]
        } else {
            &["rgb"][..]
        } {
            let topic = format!("/vfaug/camera/{cam}/{kind}");
            let n = images.get(&topic).map_or(0, |s| s.count);
            anyhow::ensure!(n == steps, "{topic}: {n} images for {steps} steps");
        }
    }
    for (i, (ep, len)) in episodes.iter().zip(&expected_len).enumerate() {
        anyhow::ensure!(
            ep.actions.len() == *len,
            "episode {i}: {} steps, its header says {len}",
            ep.actions.len()
        );
    }
    let n: usize = metadata
        .get("episodes")
        .context("no episode count")?
        .parse()?;
    anyhow::ensure!(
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

/// Verifies the CRCs of the data section (in its DataEnd record) and of the summary section (in
/// the footer), which the mcap reader does not: the chunk CRCs it checks cover the messages only,
/// not the message indexes, chunk indexes and statistics that indexed readers (Foxglove) use.
fn check_section_crcs(buf: &[u8]) -> anyhow::Result<()> {
    const FOOTER_LEN: usize = 1 + 8 + 8 + 8 + 4;
    const DATA_END_LEN: usize = 1 + 8 + 4;
    let footer_at = buf
        .len()
        .checked_sub(MCAP_MAGIC.len() + FOOTER_LEN)
        .context("too short for the MCAP footer")?;
    let footer = &buf[footer_at..footer_at + FOOTER_LEN];
    anyhow::ensure!(footer[0] == 0x02, "no footer record before the end magic");
    let summary_start = u64::from_le_bytes(footer[9..17].try_into()?);
    anyhow::ensure!(summary_start != 0, "no summary section");
    let at = usize::try_from(summary_start)
        .ok()
        .filter(|&s| s <= footer_at)
        .and_then(|s| s.checked_sub(DATA_END_LEN))
        .filter(|&a| a >= MCAP_MAGIC.len())
        .context("the footer's summary offset is out of range")?;
    let rec = &buf[at..at + DATA_END_LEN];
    anyhow::ensure!(
        rec[0] == 0x0F && rec[1..9] == 4u64.to_le_bytes(),
        "no data end record before the summary"
    );
    let saved = u32::from_le_bytes(rec[9..13].try_into()?);
    if saved != 0 {
        let calculated = crc32fast::hash(&buf[..at]);
        anyhow::ensure!(
            calculated == saved,
            "data section CRC failed (expected {saved:08X}, got {calculated:08X}): the file is \
             corrupted"
        );
    }
    // The summary CRC covers the summary and its offsets up to the footer's summary_crc field.
    let saved = u32::from_le_bytes(footer[25..29].try_into()?);
    if saved != 0 {
        let calculated = crc32fast::hash(&buf[at + DATA_END_LEN..footer_at + 25]);
        anyhow::ensure!(
            calculated == saved,
            "summary section CRC failed (expected {saved:08X}, got {calculated:08X}): the file \
             is corrupted"
        );
    }
    Ok(())
}

/// Episodes of a dataset (MCAP) or a demo file (`.vfe` episode file), told apart by magic bytes.
pub fn load_episodes(path: &Path) -> anyhow::Result<Vec<Episode>> {
    if &file_magic(path)? == MCAP_MAGIC {
        Ok(read_dataset(path)?.episodes)
    } else {
        Ok(vfaug_protocol::episodes::EpisodeSet::read(path)?.episodes)
    }
}

const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// The first 8 bytes of `path` (zero-filled if it is shorter): the MCAP magic, or `VFAUGEPS` of
/// an episode file.
fn file_magic(path: &Path) -> anyhow::Result<[u8; 8]> {
    use std::io::Read;
    let mut magic = [0u8; 8];
    let f = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    f.take(8)
        .read(&mut magic)
        .with_context(|| format!("reading {}", path.display()))?;
    Ok(magic)
}

/// `vfaug inspect` of an episode (demo) file: its checksum and structure are verified by
/// reading it.
fn inspect_episode_file(args: &crate::cli::InspectArgs, size: u64) -> anyhow::Result<()> {
    let set = vfaug_protocol::episodes::EpisodeSet::read(&args.file)?;
    let mut by = [0u64; 3];
    for e in &set.episodes {
        by[e.id.source as usize] += 1;
    }
    let transitions = set.transitions();
    println!(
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
    );
    if args.json {
        crate::print_json(&serde_json::json!({
            "file": args.file.display().to_string(),
            "valid": true,
            "kind": "episodes",
            "episodes": set.episodes.len(),
            "attempted": set.attempted,
            "by_source": {"demo": by[0], "field": by[1], "rnd": by[2]},
            "transitions": transitions,
            "seed": set.seed,
            "bytes": size,
        }))?;
    }
    Ok(())
}

/// The `vfaug inspect` command: a full validation pass (the data and summary section CRCs
/// first, then the mcap reader checks the chunk CRCs while decoding; our reader checks order,
/// lengths, finite values and counts), then a summary. An episode (demo) file is recognised by
/// its magic and verified by its SHA-256.
pub fn inspect_cmd(args: &crate::cli::InspectArgs) -> anyhow::Result<()> {
    let size = std::fs::metadata(&args.file)
        .with_context(|| format!("reading {}", args.file.display()))?
        .len();
    if &file_magic(&args.file)? == b"VFAUGEPS" {
        return inspect_episode_file(args, size);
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
    anyhow::ensure!(
        transitions_meta == transitions,
        "{}: {transitions} transitions, the metadata says {transitions_meta}",
        args.file.display()
    );
    println!(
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
    );
    if args.json {
        crate::print_json(&serde_json::json!({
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
        }))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(source: Source, demo_id: u64, k: u32, n: usize) -> Episode {
        Episode {
            id: EpisodeId { source, demo_id, k },
            success: true,
            init: [0.5; 8],
            obs: (0..n).map(|t| [t as f32 * 0.25; OBS_DIM]).collect(),
            actions: (0..n).map(|t| [-(t as f32); ACTION_DIM]).collect(),
        }
    }

    #[test]
    fn write_then_read_back() {
        let dir = std::env::temp_dir().join(format!("vfaug-mcap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("d.mcap");
        let prov = Provenance {
            seed: 4,
            config_toml: "[run]\nseed = 4\n".into(),
        };
        let mut w = DatasetWriter::create(&path, prov.clone(), &Config::default()).expect("create");
        let eps = vec![ep(Source::Demo, 0, 0, 3), ep(Source::Field, 0, 1, 5)];
        for e in &eps {
            w.write(e).expect("write");
        }
        assert!(!path.exists(), "nothing under the final name before finish");
        let c = w.finish().expect("finish");
        assert_eq!(c.transitions, 8);
        let d = read_dataset(&path).expect("read");
        assert_eq!(d.episodes, eps);
        assert_eq!(d.provenance, prov);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn schema_names_every_field() {
        let s = step_schema();
        for (name, _, _) in Observation::FIELDS.iter().chain(Action::FIELDS.iter()) {
            assert!(s.contains(name), "{name}");
        }
    }
}
