//! The streaming dataset writer: episodes in canonical order into an MCAP file under a
//! temporary name, renamed into place by `finish`; memory does not grow with the dataset.

use crate::Context;
use crate::dataset::cameras::{Cameras, ImageMessage};
use crate::dataset::cdr::Cdr;
use crate::dataset::chunks::McapOut;
use crate::dataset::foxglove;
use crate::dataset::latched::{Failure, Latched};
use crate::dataset::pipe::Sink;
use crate::dataset::schema::*;
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use vfaug_protocol::episodes::{Episode, Source};
use vfaug_protocol::layout::LAYOUT_VERSION;
use vfaug_protocol::{Action, Config, Observation, TaskConfig};

/// Provenance stored in the dataset's metadata record.
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// Run seed.
    pub seed: u64,
    /// The configuration (TOML).
    pub config_toml: String,
}

/// Counts of a written dataset. Two are equal when they describe the same file: the writer
/// thread's CPU time is left out of `==`.
#[derive(Debug, Clone, Default)]
pub struct DatasetCounts {
    /// Episodes by source: demo, field, rnd.
    pub by_source: [u64; 3],
    /// Control steps (transitions) in all.
    pub transitions: u64,
    /// SHA-256 of the finished file (hex), hashed as it was written; empty until `finish`.
    pub sha256: String,
    /// CPU time of the writer's own thread (s), when it had one ([`DatasetWriter::use_executor`]):
    /// a measurement, not part of what the dataset is (`==` leaves it out).
    pub writer_thread_cpu_s: Option<f64>,
}

impl PartialEq for DatasetCounts {
    fn eq(&self, o: &Self) -> bool {
        // Every field but the CPU time, spelled out so that a new field is not left out here.
        let Self {
            by_source,
            transitions,
            sha256,
            writer_thread_cpu_s: _,
        } = self;
        (by_source, transitions, sha256) == (&o.by_source, &o.transitions, &o.sha256)
    }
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
    w: Option<Sink<Latched>>,
    /// The first I/O error of the file under `w`, which the MCAP writer never sees (see
    /// [`Latched`]).
    failure: Failure,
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
    /// The cameras recorded (none unless `dataset.cameras.enabled`) and their channels; shared
    /// with the threads that render them.
    cameras: Arc<Cameras>,
    /// A signal stops the write at the next episode, the temporary removed (exit 130).
    _signals: crate::util::signal::Region,
}

impl std::fmt::Debug for DatasetWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DatasetWriter")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

pub(crate) fn source_name(s: Source) -> &'static str {
    s.name()
}

impl DatasetWriter {
    /// Starts the dataset of a run of `cfg` with `seed` at `path` (its provenance: the seed and
    /// the normalised configuration).
    pub fn for_run(path: &Path, cfg: &Config, seed: u64) -> crate::Result<Self> {
        let prov = Provenance {
            seed,
            config_toml: cfg.to_toml_string(),
        };
        Self::create(path, prov, cfg)
    }

    /// Starts a dataset at `path` (written as a hidden temporary file beside it), recording
    /// what `cfg.dataset` asks for (scene, cameras) with the geometry of `cfg.task`.
    pub fn create(path: &Path, prov: Provenance, cfg: &Config) -> crate::Result<Self> {
        let tmp = vfaug_protocol::episodes::temp_path(path);
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)
            .with_context(|| format!("creating {}", tmp.display()))?;
        // Every byte is written once, in order, so the file is hashed as it is written instead
        // of read back.
        let failure = Failure::default();
        let mut w = McapOut::new(
            Latched::new(file, &failure),
            "vfaug",
            &format!("vfaug {}", env!("CARGO_PKG_VERSION")),
            0,
        )?;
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
        let cameras = Arc::new(Cameras::add_channels(&mut w, cfg)?);
        let me = Self {
            _signals: crate::util::signal::Region::enter(),
            w: Some(Sink::inline(w)),
            failure,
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
            cameras,
        };
        me.check_io()?;
        Ok(me)
    }

    /// A write's outcome as this dataset's: its error, else the file's first write error.
    fn check(&self, r: crate::Result<()>) -> crate::Result<()> {
        r.with_context(|| format!("writing the dataset {}", self.path.display()))?;
        self.check_io()
    }

    /// The first write error of the file, if one happened, as the error of this dataset.
    fn check_io(&self) -> crate::Result<()> {
        match self.failure.take() {
            Some(e) => {
                Err(e).with_context(|| format!("writing the dataset {}", self.path.display()))
            }
            None => Ok(()),
        }
    }

    /// The MCAP sink, until `finish`.
    fn sink(&mut self) -> crate::Result<&mut Sink<Latched>> {
        self.w.as_mut().context("the dataset writer is finished")
    }

    fn msg(&mut self, channel: u16, t: u64, data: &[u8]) -> crate::Result<()> {
        let header = MessageHeader {
            channel_id: channel,
            sequence: self.seq,
            log_time: t,
            publish_time: t,
        };
        self.seq = self.seq.wrapping_add(1);
        let r = self.sink()?.write(&header, data);
        self.check(r)
    }

    /// Appends episodes in the order given.
    pub fn write_all(&mut self, eps: &[Episode]) -> crate::Result<()> {
        eps.iter().try_for_each(|ep| self.write(ep))
    }

    /// Appends one episode (call in canonical order).
    pub fn write(&mut self, ep: &Episode) -> crate::Result<()> {
        crate::util::signal::check()?;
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
        let (cams, dt) = (Arc::clone(&self.cameras), self.dt_ns);
        let stamp = move |t: usize| t0 + t as u64 * dt;
        // Steps are observation–action pairs: as many as the shorter of the two.
        let steps = &ep.obs[..ep.obs.len().min(ep.actions.len())];
        cams.render_each(steps, stamp, |t, images| {
            self.write_step(ep, index, t, stamp(t), images, &mut c)
        })?;
        self.clock_ns = t0 + ep.actions.len() as u64 * self.dt_ns + GAP_NS;
        self.counts.by_source[ep.id.source as usize] += 1;
        self.counts.transitions += ep.actions.len() as u64;
        Ok(())
    }

    /// Writes step `t` of episode `index` at time `ts` with its images.
    fn write_step(
        &mut self,
        ep: &Episode,
        index: u32,
        t: usize,
        ts: u64,
        images: Vec<ImageMessage>,
        c: &mut Cdr,
    ) -> crate::Result<()> {
        let (o, a) = (&ep.obs[t], &ep.actions[t]);
        c.reset();
        c.u32(index);
        c.u32(t as u32);
        c.f32s(o);
        c.f32s(a);
        self.msg(self.step_ch, ts, &c.0)?;
        if let Some((scene_ch, tf_ch)) = self.scene {
            let obs = Observation::from_array(o);
            let boxes = vfaug_worker::scene::boxes(&self.task, &obs);
            foxglove::scene_update(c, ts, &boxes);
            self.msg(scene_ch, ts, &c.0)?;
            foxglove::frame_transforms(c, ts, &obs);
            self.msg(tf_ch, ts, &c.0)?;
        }
        for (ch, bytes) in images {
            self.msg(ch, ts, &bytes)?;
        }
        Ok(())
    }

    /// Sets the writer up for a run on `exec`: the camera images render on its render threads,
    /// and where `exec` asks for it (a pool, whose loop thread merges the workers' results) the
    /// file is written on threads of its own. The file is the same either way.
    pub fn use_executor(&mut self, exec: &dyn crate::exec::Executor) -> crate::Result<()> {
        let render = exec.render_threads();
        self.set_render_threads(render);
        if exec.writer_thread() {
            self.write_on_own_thread(render.max(exec.active_workers()))?;
        }
        Ok(())
    }

    /// From here on, writes the file on a thread of its own (the records, checksums and the
    /// writes, beside the caller's encoding) and compresses its chunks on one thread more for
    /// every four of the `feeders` (workers or render threads) producing its messages; the
    /// file is the same.
    pub fn write_on_own_thread(&mut self, feeders: usize) -> crate::Result<()> {
        self.pipe(
            crate::dataset::pipe::BATCH_BYTES,
            feeders.div_ceil(4).max(1),
        )
    }

    /// Moves the file's writing to a thread of its own, the messages handed over `batch_bytes`
    /// at a time, with chunks compressed on `compressors` threads (0: on the writer's).
    pub(crate) fn pipe(&mut self, batch_bytes: usize, compressors: usize) -> crate::Result<()> {
        let sink = self.sink()?;
        if let Some(w) = sink.writer_mut() {
            w.compress_on(compressors)
                .context("starting the chunk compression threads")?;
        }
        sink.pipe(batch_bytes)
            .context("starting the dataset writer thread")
    }

    /// Renders the camera images on `n` threads (default 1): a run's worker count, so a pool
    /// of n workers renders n frames at a time. The file is the same for any `n`.
    pub fn set_render_threads(&mut self, n: usize) {
        // Only a running `write` holds a second reference.
        if let Some(c) = Arc::get_mut(&mut self.cameras) {
            c.set_threads(n);
        }
    }

    /// Counts so far.
    pub fn counts(&self) -> &DatasetCounts {
        &self.counts
    }

    /// Writes the metadata record and the summary, then renames the file into place.
    pub fn finish(mut self) -> crate::Result<DatasetCounts> {
        crate::util::signal::check()?;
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
                crate::util::hash::sha256_hex(self.prov.config_toml.as_bytes()),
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
                self.cameras
                    .channels
                    .iter()
                    .map(|c| c.0.name())
                    .collect::<Vec<_>>()
                    .join(","),
            ),
            ("camera_width", self.cameras.config().width.to_string()),
            ("camera_height", self.cameras.config().height.to_string()),
            ("camera_depth", self.cameras.config().depth.to_string()),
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
        let (sha, cpu) =
            r.with_context(|| format!("writing the dataset {}", self.path.display()))?;
        Ok(DatasetCounts {
            sha256: sha,
            writer_thread_cpu_s: cpu,
            ..self.counts.clone()
        })
    }

    /// Writes the metadata and the summary, renames the file into place and returns its SHA-256
    /// and the writer thread's CPU time.
    fn finish_file(
        &self,
        sink: Sink<Latched>,
        metadata: BTreeMap<String, String>,
    ) -> crate::Result<(String, Option<f64>)> {
        let (mut w, cpu) = sink.into_writer()?;
        w.write_metadata("vfaug", &metadata)?;
        let latched = w.finish()?;
        if let Some(e) = self.failure.take() {
            return Err(e.into());
        }
        let (file, sha) = latched.into_file().context("flushing")?;
        file.sync_all().context("syncing")?;
        std::fs::rename(&self.tmp, &self.path)
            .with_context(|| format!("renaming {} into place", self.tmp.display()))?;
        Ok((sha, cpu))
    }
}

impl Drop for DatasetWriter {
    fn drop(&mut self) {
        // Unfinished (an error or an interrupt): nothing may remain, not even the temporary.
        if let Some(w) = self.w.take() {
            // The writer thread, if any, ends first.
            drop(w);
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Sorts the schema and channel records of the summary section by id and fixes the footer CRC.
///
/// mcap 0.24 writes the summary's repeated schemas and channels in `HashMap` order, which changes
/// from run to run; readers need them (Python's `mcap` looks channels up in the summary), so
/// the dataset has them in id order (`chunks::McapOut` writes them so). Records only move within
/// their group, so every offset stays valid; only the summary CRC changes. What the datasets
/// written through the crate were given, and now the tests' way to compare its files with ours.
#[cfg(test)]
pub(crate) fn canonicalize_summary(file: &std::fs::File) -> crate::Result<()> {
    use std::os::unix::fs::FileExt;
    const FOOTER_LEN: u64 = 1 + 8 + 8 + 8 + 4;
    const MAGIC_LEN: u64 = 8;
    let len = file.metadata()?.len();
    crate::ensure!(len > FOOTER_LEN + MAGIC_LEN, "file too short");
    let footer_at = len - MAGIC_LEN - FOOTER_LEN;
    let mut footer = [0u8; FOOTER_LEN as usize];
    file.read_exact_at(&mut footer, footer_at)?;
    crate::ensure!(footer[0] == 0x02, "no footer record");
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
        crate::ensure!(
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
        crate::ensure!(e <= tail.len(), "summary group out of range");
        let mut recs: Vec<(u16, Vec<u8>)> = Vec::new();
        let mut p = s;
        while p < e {
            let rec_len = u64_at(&tail, p + 1) as usize;
            let end = p + 9 + rec_len;
            crate::ensure!(end <= e && rec_len >= 2, "malformed summary record");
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
