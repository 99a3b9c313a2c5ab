//! Reading a dataset one episode at a time, for exports whose memory must stay flat in the
//! dataset's size: the file goes through mcap's sans-I/O linear reader (a read buffer and one
//! decompressed chunk at a time), and each episode is handed over as soon as the next one begins.
//!
//! The checks are [`super::reader`]'s, in streaming form: the metadata record (dataset and layout
//! versions) is read first, from the summary section's metadata index, so a file of another
//! layout is refused by name before any step is decoded; episode and step order, lengths against
//! the episode headers, finite values and the episode count against the metadata as the file is
//! read; the chunk, data-section and summary-section CRCs by the linear reader.

use crate::Context;
use crate::dataset::cdr::CdrReader;
use crate::dataset::reader::MCAP_MAGIC;
use crate::dataset::schema::*;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::{BTreeMap, HashMap};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;
use vfaug_protocol::episodes::Episode;

/// What a streamed read found, besides the episodes.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamSummary {
    /// The `vfaug` metadata record.
    pub metadata: BTreeMap<String, String>,
    /// Episodes read.
    pub episodes: usize,
    /// Transitions read.
    pub transitions: u64,
}

/// The `vfaug` metadata record of the dataset at `path`, found through the summary section's
/// metadata index (a few reads at the end of the file), checked for the versions this build
/// reads.
pub fn read_metadata(path: &Path) -> crate::Result<BTreeMap<String, String>> {
    let what = || format!("{} is not a valid vfaug dataset", path.display());
    let mut f = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let len = f.metadata()?.len();
    const FOOTER_LEN: u64 = 1 + 8 + 8 + 8 + 4;
    let tail = FOOTER_LEN + MCAP_MAGIC.len() as u64;
    let mut magic = [0u8; 8];
    crate::ensure!(
        f.read_exact(&mut magic).is_ok() && magic[..] == MCAP_MAGIC[..],
        "{}: it does not start with the MCAP magic ({len} bytes): not an MCAP file, or \
         corrupted",
        what()
    );
    crate::ensure!(
        len >= tail + MCAP_MAGIC.len() as u64,
        "{}: it does not end with the MCAP footer and magic ({len} bytes): the file is \
         truncated (an interrupted write or a partial copy) or damaged at its end",
        what()
    );
    f.seek(SeekFrom::Start(len - tail))?;
    let mut footer = vec![0u8; tail as usize];
    f.read_exact(&mut footer)?;
    crate::ensure!(
        footer[FOOTER_LEN as usize..] == MCAP_MAGIC[..],
        "{}: it does not end with the MCAP footer and magic ({len} bytes): the file is \
         truncated (an interrupted write or a partial copy) or damaged at its end",
        what()
    );
    crate::ensure!(
        footer[0] == 0x02,
        "{}: no footer record before the end magic",
        what()
    );
    let summary_start = u64::from_le_bytes(footer[9..17].try_into()?);
    crate::ensure!(
        summary_start >= (MCAP_MAGIC.len() + DATA_END_LEN) as u64 && summary_start <= len - tail,
        "{}: no summary section, or the footer's summary offset is out of range",
        what()
    );
    check_section_crcs(&mut f, summary_start, &footer).with_context(what)?;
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
            .with_context(|| format!("{}: a summary record runs past the end", what()))?;
        if let mcap::records::Record::MetadataIndex(m) = mcap::parse_record(op, body)?
            && m.name == "vfaug"
        {
            found = Some((m.offset, m.length));
        }
        at += 9 + n;
    }
    let (offset, length) = found.with_context(|| format!("{}: no `vfaug` metadata", what()))?;
    crate::ensure!(
        offset
            .checked_add(length)
            .is_some_and(|e| e <= summary_start)
            && length >= 9,
        "{}: the metadata index points outside the data section",
        what()
    );
    f.seek(SeekFrom::Start(offset))?;
    let mut rec = vec![0u8; length as usize];
    f.read_exact(&mut rec)?;
    let metadata = match mcap::parse_record(rec[0], &rec[9..])? {
        mcap::records::Record::Metadata(m) => m.metadata,
        _ => crate::bail!("{}: the metadata index points at another record", what()),
    };
    crate::dataset::reader::check_versions(&metadata).with_context(what)?;
    Ok(metadata)
}

const DATA_END_LEN: usize = 1 + 8 + 4;

/// [`crate::dataset::reader::check_section_crcs`] over a file, a block at a time: the data
/// section's CRC (in its DataEnd record) and the summary section's (in the footer), before any
/// message is decoded, so a damaged file is named as the in-memory reader names it.
fn check_section_crcs(
    f: &mut std::fs::File,
    summary_start: u64,
    footer: &[u8],
) -> crate::Result<()> {
    let at = summary_start - DATA_END_LEN as u64;
    f.seek(SeekFrom::Start(at))?;
    let mut rec = [0u8; DATA_END_LEN];
    f.read_exact(&mut rec)?;
    crate::ensure!(
        rec[0] == 0x0F && rec[1..9] == 4u64.to_le_bytes(),
        "no data end record before the summary"
    );
    let crc_of = |f: &mut std::fs::File, from: u64, n: u64| -> crate::Result<u32> {
        f.seek(SeekFrom::Start(from))?;
        let mut h = crc32fast::Hasher::new();
        let mut buf = vec![0u8; 1 << 20];
        let mut left = n;
        while left > 0 {
            let k = left.min(buf.len() as u64) as usize;
            f.read_exact(&mut buf[..k])?;
            h.update(&buf[..k]);
            left -= k as u64;
        }
        Ok(h.finalize())
    };
    let saved = u32::from_le_bytes(rec[9..13].try_into()?);
    if saved != 0 {
        let calculated = crc_of(f, 0, at)?;
        crate::ensure!(
            calculated == saved,
            "data section CRC failed (expected {saved:08X}, got {calculated:08X}): the file is \
             corrupted"
        );
    }
    // The summary CRC covers the summary and its offsets up to the footer's summary_crc field.
    let saved = u32::from_le_bytes(footer[25..29].try_into()?);
    if saved != 0 {
        let footer_at = f.metadata()?.len() - footer.len() as u64;
        let calculated = crc_of(f, summary_start, footer_at + 25 - summary_start)?;
        crate::ensure!(
            calculated == saved,
            "summary section CRC failed (expected {saved:08X}, got {calculated:08X}): the file \
             is corrupted"
        );
    }
    Ok(())
}

/// Calls `f(index, episode)` for every episode of the dataset at `path`, in file order, holding
/// one episode at a time. An error from `f` stops the read and is returned.
pub fn for_each_episode(
    path: &Path,
    mut f: impl FnMut(usize, Episode) -> crate::Result<()>,
) -> crate::Result<StreamSummary> {
    let metadata = read_metadata(path)?;
    let what = || format!("{} is not a valid vfaug dataset", path.display());
    let mut file =
        std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            // The largest record vfaug writes is a chunk; anything far above is damage.
            .with_record_length_limit(1 << 30),
    );
    let mut topics: HashMap<u16, String> = HashMap::new();
    let mut current: Option<(Episode, usize)> = None;
    let (mut episodes, mut transitions) = (0usize, 0u64);
    // Hands the finished episode to `f` once its length is checked against its header.
    let mut finish = |cur: &mut Option<(Episode, usize)>, episodes: &mut usize| {
        if let Some((ep, len)) = cur.take() {
            crate::ensure!(
                ep.actions.len() == len,
                "episode {episodes}: {} steps, its header says {len}",
                ep.actions.len()
            );
            transitions += len as u64;
            f(*episodes, ep)?;
            *episodes += 1;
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
                                finish(&mut current, &mut episodes).with_context(what)?;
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
                            // Visualisation and camera streams: not part of the episodes.
                            _ => {}
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    finish(&mut current, &mut episodes).with_context(what)?;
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
        metadata,
        episodes,
        transitions,
    })
}
