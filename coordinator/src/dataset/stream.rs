//! Reading a dataset one episode at a time, for exports whose memory must stay flat in the
//! dataset's size: the file goes through mcap's sans-I/O linear reader (a read buffer and one
//! decompressed chunk at a time), and each episode is handed over as soon as the next one begins.
//!
//! The checks are [`super::reader`]'s, in streaming form: the metadata record (dataset and layout
//! versions) is read first, from the summary section's metadata index, so a file of another
//! layout is refused by name before any step is decoded; episode and step order, lengths against
//! the episode headers, finite values and the episode count against the metadata as the file is
//! read; the data- and summary-section CRCs on opening (a pass over the file, a block at a
//! time), the chunk CRCs by the linear reader.

use crate::Context;
use crate::dataset::cdr::CdrReader;
use crate::dataset::reader::{
    CAMERA_PREFIX, ImageStream, MCAP_MAGIC, camera_topics, check_section_crcs, check_versions,
    image_message,
};
use crate::dataset::schema::*;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::{BTreeMap, HashMap};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use vfaug_protocol::episodes::Episode;

/// What a streamed read found, besides the episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamSummary {
    /// Episodes read.
    pub episodes: usize,
    /// Transitions read.
    pub transitions: u64,
}

/// A dataset opened for reading one episode at a time: its metadata and section CRCs checked
/// once, up front.
#[derive(Debug, Clone)]
pub struct DatasetStream {
    path: PathBuf,
    metadata: BTreeMap<String, String>,
    /// Advanced by each episode's transitions as it is handed on.
    progress: Option<indicatif::ProgressBar>,
}

impl DatasetStream {
    /// Opens the dataset at `path`: checks its section CRCs (a pass over the file, a block at a
    /// time, with the in-memory reader's messages) and reads the `vfaug` metadata record through
    /// the summary section's metadata index, checked for the versions this build reads.
    pub fn open(path: &Path) -> crate::Result<Self> {
        let mut f =
            std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
        let metadata = read_metadata(&mut f)
            .with_context(|| format!("{} is not a valid vfaug dataset", path.display()))?;
        Ok(Self {
            path: path.to_path_buf(),
            metadata,
            progress: None,
        })
    }

    /// Shows the reads on a progress bar over the metadata's transition count, with rate and
    /// ETA (hidden when `quiet` or stderr is not a terminal).
    pub fn with_progress(mut self, what: &str, quiet: bool) -> Self {
        let n = self
            .metadata
            .get("transitions")
            .and_then(|t| t.parse().ok())
            .unwrap_or(0);
        self.progress = Some(crate::util::progress::bar(n, what, quiet));
        self
    }

    /// The `vfaug` metadata record.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }
}

fn read_metadata(f: &mut std::fs::File) -> crate::Result<BTreeMap<String, String>> {
    let len = f.metadata()?.len();
    const FOOTER_LEN: u64 = 1 + 8 + 8 + 8 + 4;
    let tail = FOOTER_LEN + MCAP_MAGIC.len() as u64;
    let mut magic = [0u8; 8];
    crate::ensure!(
        f.read_exact(&mut magic).is_ok() && magic[..] == MCAP_MAGIC[..],
        "it does not start with the MCAP magic ({len} bytes): not an MCAP file, or corrupted"
    );
    let mut footer = vec![0u8; tail as usize];
    crate::ensure!(
        len >= tail + MCAP_MAGIC.len() as u64
            && f.seek(SeekFrom::Start(len - tail)).is_ok()
            && f.read_exact(&mut footer).is_ok()
            && footer[FOOTER_LEN as usize..] == MCAP_MAGIC[..],
        "it does not end with the MCAP footer and magic ({len} bytes): the file is truncated \
         (an interrupted write or a partial copy) or damaged at its end"
    );
    // Also checks the footer record and the summary offset.
    check_section_crcs(f)?;
    let summary_start = u64::from_le_bytes(footer[9..17].try_into()?);
    f.seek(SeekFrom::Start(summary_start))?;
    let mut summary = vec![0u8; (len - tail - summary_start) as usize];
    f.read_exact(&mut summary)?;
    let mut at = 0usize;
    let mut found = None;
    while at + 9 <= summary.len() {
        let op = summary[at];
        let n = u64::from_le_bytes(summary[at + 1..at + 9].try_into()?) as usize;
        let body = summary
            .get(at + 9..at + 9 + n)
            .context("a summary record runs past the end")?;
        if let mcap::records::Record::MetadataIndex(m) = mcap::parse_record(op, body)?
            && m.name == "vfaug"
        {
            found = Some((m.offset, m.length));
        }
        at += 9 + n;
    }
    let (offset, length) = found.context("no `vfaug` metadata")?;
    crate::ensure!(
        offset
            .checked_add(length)
            .is_some_and(|e| e <= summary_start)
            && length >= 9,
        "the metadata index points outside the data section"
    );
    f.seek(SeekFrom::Start(offset))?;
    let mut rec = vec![0u8; length as usize];
    f.read_exact(&mut rec)?;
    let metadata = match mcap::parse_record(rec[0], &rec[9..])? {
        mcap::records::Record::Metadata(m) => m.metadata,
        _ => crate::bail!("the metadata index points at another record"),
    };
    check_versions(&metadata)?;
    Ok(metadata)
}

/// The camera images of one episode by topic, one per step (empty without cameras).
pub type EpisodeImages = BTreeMap<String, ImageStream>;

impl DatasetStream {
    /// Calls `f(index, episode)` for every episode, in file order, holding one episode at a
    /// time. An error from `f` stops the read and is returned. Camera images are checked, not
    /// kept.
    pub fn for_each_episode(
        &self,
        mut f: impl FnMut(usize, Episode) -> crate::Result<()>,
    ) -> crate::Result<StreamSummary> {
        let pb = self.progress.as_ref();
        for_each_episode(&self.path, &self.metadata, false, |i, ep, _| {
            let n = ep.actions.len() as u64;
            f(i, ep)?;
            pb.inspect(|pb| pb.inc(n));
            Ok(())
        })
    }

    /// [`Self::for_each_episode`] with the episode's camera images (one per step and camera
    /// topic, checked against the metadata's cameras).
    pub fn for_each_episode_with_images(
        &self,
        mut f: impl FnMut(usize, Episode, &EpisodeImages) -> crate::Result<()>,
    ) -> crate::Result<StreamSummary> {
        let pb = self.progress.as_ref();
        for_each_episode(&self.path, &self.metadata, true, |i, ep, images| {
            let n = ep.actions.len() as u64;
            f(i, ep, images)?;
            pb.inspect(|pb| pb.inc(n));
            Ok(())
        })
    }
}

fn for_each_episode(
    path: &Path,
    metadata: &BTreeMap<String, String>,
    keep_images: bool,
    mut f: impl FnMut(usize, Episode, &EpisodeImages) -> crate::Result<()>,
) -> crate::Result<StreamSummary> {
    let what = || format!("{} is not a valid vfaug dataset", path.display());
    let mut file =
        std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            // The section CRCs were checked when the stream was opened.
            .with_validate_data_section_crc(false)
            .with_validate_summary_section_crc(false)
            // The largest record vfaug writes is a chunk; anything far above is damage.
            .with_record_length_limit(1 << 30),
    );
    let mut topics: HashMap<u16, String> = HashMap::new();
    let mut current: Option<(Episode, usize)> = None;
    let (mut episodes, mut transitions) = (0usize, 0u64);
    let cameras = camera_topics(metadata);
    let mut images = EpisodeImages::new();
    // Hands the finished episode to `f` once its length (and its image count per camera) is
    // checked against its header.
    let mut finish =
        |cur: &mut Option<(Episode, usize)>, images: &mut EpisodeImages, episodes: &mut usize| {
            if let Some((ep, len)) = cur.take() {
                crate::ensure!(
                    ep.actions.len() == len,
                    "episode {episodes}: {} steps, its header says {len}",
                    ep.actions.len()
                );
                for topic in &cameras {
                    let n = images.get(topic).map_or(0, |s| s.count);
                    crate::ensure!(
                        n == len as u64,
                        "episode {episodes}: {n} images on {topic} for {len} steps"
                    );
                }
                transitions += len as u64;
                f(*episodes, ep, images)?;
                *episodes += 1;
            }
            for s in images.values_mut() {
                s.data.clear();
                s.count = 0;
            }
            Ok::<(), crate::Error>(())
        };
    while let Some(ev) = reader.next_event() {
        match ev.with_context(what)? {
            LinearReadEvent::ReadRequest(need) => {
                let n = file
                    .read(reader.insert(need))
                    .with_context(|| format!("reading {}", path.display()))?;
                reader.notify_read(n);
            }
            LinearReadEvent::Record { opcode, data } => {
                match mcap::parse_record(opcode, data).with_context(what)? {
                    mcap::records::Record::Channel(c) => {
                        topics.insert(c.id, c.topic);
                    }
                    mcap::records::Record::Message { header, data } => {
                        let topic = topics
                            .get(&header.channel_id)
                            .with_context(|| format!("{}: a message before its channel", what()))?;
                        let mut r = CdrReader::new(&data)?;
                        match topic.as_str() {
                            EPISODE_TOPIC => {
                                finish(&mut current, &mut images, &mut episodes)
                                    .with_context(what)?;
                                current = Some(
                                    crate::dataset::reader::episode_header(&mut r, episodes)
                                        .with_context(what)?,
                                );
                            }
                            STEP_TOPIC => {
                                let (e, t, o, a) = crate::dataset::reader::step_record(&mut r)
                                    .with_context(what)?;
                                let (ep, _) =
                                    current.as_mut().filter(|_| e == episodes).with_context(
                                        || format!("{}: step of episode {e} out of order", what()),
                                    )?;
                                crate::ensure!(
                                    t == ep.obs.len(),
                                    "{}: episode {e}: step {t} out of order",
                                    what()
                                );
                                ep.obs.push(o);
                                ep.actions.push(a);
                            }
                            topic if topic.starts_with(CAMERA_PREFIX) => {
                                crate::ensure!(
                                    current.is_some(),
                                    "{}: an image before the first episode",
                                    what()
                                );
                                image_message(&mut r, topic, keep_images, &mut images)
                                    .with_context(what)?;
                            }
                            // Visualisation streams: not part of the episodes.
                            _ => {}
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    finish(&mut current, &mut images, &mut episodes).with_context(what)?;
    let n: usize = metadata
        .get("episodes")
        .context("no episode count")?
        .parse()?;
    crate::ensure!(
        n == episodes,
        "{}: {episodes} episodes, the metadata says {n}",
        what()
    );
    Ok(StreamSummary {
        episodes,
        transitions,
    })
}
