//! Our MCAP writer: the bytes of the mcap crate's `Writer` (0.24, with the options the dataset
//! writes: LZ4 chunks of 768 KiB without seeking, message and chunk indexes, statistics, the
//! summary repeated, every CRC), with the chunks compressed on threads of their own.
//!
//! Why: one coordinator writes the whole file, and compressing it on one thread bounded the
//! workers it can feed (about 30 without cameras, 9 with them: the images' LZ4). Each chunk is
//! its own LZ4 frame, so chunks compress independently; they are written in order as they come
//! back. The bytes do not change, checked against the crate (`tests`): an LZ4 frame's bytes
//! depend on how its input was split into writes, so a chunk records the writes the crate makes
//! into its compressor (record by record, field by field) and replays them.

mod pack;
#[cfg(test)]
mod tests;

use mcap::records::{MessageHeader, op};
use pack::{Open, Packed, Packers, pack};
use std::collections::BTreeMap;
use std::io::{self, Write};

/// The crate's chunk size: a chunk closes before a message once its records exceed it.
const CHUNK_SIZE: usize = 768 * 1024;

/// Little-endian record fields, as the crate serializes them.
#[derive(Default)]
struct Fields(Vec<u8>);

impl Fields {
    fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn str(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32);
        self.0.extend_from_slice(s.as_bytes());
        self
    }
    fn string_map(&mut self, m: &BTreeMap<String, String>) -> &mut Self {
        self.u32(m.iter().map(|(k, v)| 8 + k.len() + v.len()).sum::<usize>() as u32);
        for (k, v) in m {
            self.str(k).str(v);
        }
        self
    }
    fn int_map(&mut self, m: &BTreeMap<u16, u64>) -> &mut Self {
        self.u32((m.len() * 10) as u32);
        for (k, v) in m {
            self.u16(*k).u64(*v);
        }
        self
    }
}

/// A schema or channel as added: its content, to give content added twice its first id (as the
/// crate does), and its record's body, written into the open chunk and again in the summary.
struct Added<C> {
    content: C,
    body: Vec<u8>,
}

/// A schema's name, encoding and data.
type SchemaContent = (String, String, Vec<u8>);

/// A channel's schema id, topic, message encoding and metadata.
type ChannelContent = (u16, String, String, BTreeMap<String, String>);

/// A record's opcode and length, the 9 bytes before its body.
fn prefix(opcode: u8, len: usize) -> [u8; 9] {
    let mut p = [opcode; 9];
    p[1..].copy_from_slice(&(len as u64).to_le_bytes());
    p
}

/// One chunk's entry in the summary.
struct ChunkIndex {
    bounds: (u64, u64),
    start: u64,
    length: u64,
    index_offsets: BTreeMap<u16, u64>,
    index_length: u64,
    compressed_size: u64,
    uncompressed_size: u64,
}

/// An MCAP file written as the mcap crate writes it, its chunks compressed on threads.
pub(crate) struct McapOut<W: Write> {
    out: W,
    /// Bytes written, and the CRC of the data section so far.
    pos: u64,
    crc: crc32fast::Hasher,
    schemas: Vec<Added<SchemaContent>>,
    channels: Vec<Added<ChannelContent>>,
    open: Open,
    /// `None`: chunks compress on the caller's thread.
    packers: Option<Packers>,
    /// Chunks sent to the threads at most, before the writer waits for the oldest.
    most_in_flight: usize,
    chunks: Vec<ChunkIndex>,
    bounds: Option<(u64, u64)>,
    counts: BTreeMap<u16, u64>,
    metadata: Vec<(u64, u64, String)>,
}

fn widen(b: Option<(u64, u64)>, t: u64) -> Option<(u64, u64)> {
    Some(b.map_or((t, t), |(s, e)| (s.min(t), e.max(t))))
}

impl<W: Write> McapOut<W> {
    /// Starts a file on `out` (magic and header record) whose chunks compress on `threads`
    /// threads (0: on the caller's).
    pub(crate) fn new(
        mut out: W,
        profile: &str,
        library: &str,
        threads: usize,
    ) -> io::Result<Self> {
        let mut h = Fields::default();
        h.str(profile).str(library);
        let mut head = mcap::MAGIC.to_vec();
        head.extend_from_slice(&prefix(op::HEADER, h.0.len()));
        head.extend_from_slice(&h.0);
        out.write_all(&head)?;
        let mut crc = crc32fast::Hasher::new();
        crc.update(&head);
        let mut me = Self {
            out,
            pos: head.len() as u64,
            crc,
            schemas: Vec::new(),
            channels: Vec::new(),
            open: Open::default(),
            packers: None,
            most_in_flight: 0,
            chunks: Vec::new(),
            bounds: None,
            counts: BTreeMap::new(),
            metadata: Vec::new(),
        };
        me.compress_on(threads)?;
        Ok(me)
    }

    /// Compresses the chunks from here on on `threads` threads (0: on the caller's); the bytes
    /// are the same.
    pub(crate) fn compress_on(&mut self, threads: usize) -> io::Result<()> {
        // Chunks sent to threads before are written first; the open chunk stays open (the
        // setup records share the first chunk with the first messages).
        while self.write_next(true)? {}
        self.packers = if threads > 0 {
            Some(Packers::start(threads)?)
        } else {
            None
        };
        self.most_in_flight = 2 * threads;
        Ok(())
    }

    /// Adds a schema (written into the open chunk) and returns its id; the same content again
    /// gets the same id.
    pub(crate) fn add_schema(
        &mut self,
        name: &str,
        encoding: &str,
        data: &[u8],
    ) -> io::Result<u16> {
        let content = (name.to_string(), encoding.to_string(), data.to_vec());
        if let Some(i) = self.schemas.iter().position(|x| x.content == content) {
            return Ok(i as u16 + 1);
        }
        let id = u16::try_from(self.schemas.len() + 1)
            .map_err(|_| io::Error::other("too many schemas"))?;
        let mut h = Fields::default();
        h.u16(id).str(name).str(encoding);
        let len = (data.len() as u32).to_le_bytes();
        // Into the chunk in the crate's three writes: header fields, data length, data.
        self.open.record(op::SCHEMA, &[&h.0, &len, data]);
        h.0.extend_from_slice(&len);
        h.0.extend_from_slice(data);
        self.schemas.push(Added { content, body: h.0 });
        Ok(id)
    }

    /// Adds a channel (written into the open chunk) and returns its id; the same content again
    /// gets the same id.
    pub(crate) fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> io::Result<u16> {
        let content = (
            schema_id,
            topic.to_string(),
            encoding.to_string(),
            metadata.clone(),
        );
        if let Some(i) = self.channels.iter().position(|x| x.content == content) {
            return Ok(i as u16 + 1);
        }
        if schema_id != 0 && usize::from(schema_id) > self.schemas.len() {
            return Err(io::Error::other(format!(
                "channel {topic}: no schema {schema_id}"
            )));
        }
        let id = u16::try_from(self.channels.len() + 1)
            .map_err(|_| io::Error::other("too many channels"))?;
        let mut r = Fields::default();
        r.u16(id)
            .u16(schema_id)
            .str(topic)
            .str(encoding)
            .string_map(metadata);
        self.open.record(op::CHANNEL, &[&r.0]);
        self.channels.push(Added { content, body: r.0 });
        Ok(id)
    }

    /// Writes a message to a channel added before.
    pub(crate) fn write_to_known_channel(
        &mut self,
        header: &MessageHeader,
        data: &[u8],
    ) -> io::Result<()> {
        let ch = header.channel_id;
        if ch == 0 || usize::from(ch) > self.channels.len() {
            return Err(io::Error::other(format!("no channel {ch}")));
        }
        let t = header.log_time;
        self.bounds = widen(self.bounds, t);
        *self.counts.entry(ch).or_insert(0) += 1;
        if self.open.bytes.len() > CHUNK_SIZE {
            self.close_chunk()?;
        }
        let o = &mut self.open;
        o.bounds = widen(o.bounds, t);
        let at = o.bytes.len() as u64;
        o.indexes.entry(ch).or_default().push((t, at));
        // The header field by field, as the crate writes it.
        let parts: [&[u8]; 5] = [
            &ch.to_le_bytes(),
            &header.sequence.to_le_bytes(),
            &t.to_le_bytes(),
            &header.publish_time.to_le_bytes(),
            data,
        ];
        o.record(op::MESSAGE, &parts);
        Ok(())
    }

    fn put(&mut self, b: &[u8]) -> io::Result<()> {
        self.out.write_all(b)?;
        self.crc.update(b);
        self.pos += b.len() as u64;
        Ok(())
    }

    /// Closes the open chunk, if any: compresses it here or sends it to the threads, and
    /// writes the chunks that are back in their turn.
    fn close_chunk(&mut self) -> io::Result<()> {
        if self.open.bytes.is_empty() {
            return Ok(());
        }
        let open = std::mem::take(&mut self.open);
        let Some(p) = &mut self.packers else {
            return self.emit(pack(open)?);
        };
        p.send(open)?;
        let wait_for = p.in_flight().saturating_sub(self.most_in_flight);
        for _ in 0..wait_for {
            self.write_next(true)?;
        }
        while self.write_next(false)? {}
        Ok(())
    }

    /// Writes the next chunk back from the threads (waiting for it if `wait`); whether one was.
    fn write_next(&mut self, wait: bool) -> io::Result<bool> {
        let Some(p) = &mut self.packers else {
            return Ok(false);
        };
        match p.next(wait)? {
            Some(packed) => self.emit(packed).map(|()| true),
            None => Ok(false),
        }
    }

    /// Closes the open chunk and writes every chunk still out.
    fn close_all(&mut self) -> io::Result<()> {
        self.close_chunk()?;
        while self.write_next(true)? {}
        Ok(())
    }

    /// Writes a compressed chunk and its message indexes.
    fn emit(&mut self, p: Packed) -> io::Result<()> {
        let start = self.pos;
        let bounds = p.bounds.unwrap_or((0, 0));
        let mut h = Fields::default();
        h.u64(bounds.0)
            .u64(bounds.1)
            .u64(p.uncompressed_size)
            .u32(p.uncompressed_crc)
            .str("lz4")
            .u64(p.data.len() as u64);
        self.put(&prefix(op::CHUNK, h.0.len() + p.data.len()))?;
        self.put(&h.0)?;
        self.put(&p.data)?;
        let length = self.pos - start;
        let indexes_at = self.pos;
        let mut index_offsets = BTreeMap::new();
        for (ch, entries) in &p.indexes {
            index_offsets.insert(*ch, self.pos);
            let mut r = Fields::default();
            r.u16(*ch).u32((entries.len() * 16) as u32);
            for (t, at) in entries {
                r.u64(*t).u64(*at);
            }
            self.record(op::MESSAGE_INDEX, &r.0)?;
        }
        self.chunks.push(ChunkIndex {
            bounds,
            start,
            length,
            index_offsets,
            index_length: self.pos - indexes_at,
            compressed_size: p.data.len() as u64,
            uncompressed_size: p.uncompressed_size,
        });
        Ok(())
    }

    /// A record outside the chunks: opcode, length, body.
    fn record(&mut self, opcode: u8, body: &[u8]) -> io::Result<()> {
        self.put(&prefix(opcode, body.len()))?;
        self.put(body)
    }

    /// Closes the open chunk and writes every chunk out, then flushes the writer (what the
    /// crate's `flush` does; the tests compare files with a flush mid-way).
    #[cfg(test)]
    pub(crate) fn flush(&mut self) -> io::Result<()> {
        self.close_all()?;
        self.out.flush()
    }

    /// Writes a metadata record (after closing the open chunk).
    pub(crate) fn write_metadata(
        &mut self,
        name: &str,
        metadata: &BTreeMap<String, String>,
    ) -> io::Result<()> {
        self.close_all()?;
        let offset = self.pos;
        let mut r = Fields::default();
        r.str(name).string_map(metadata);
        self.record(op::METADATA, &r.0)?;
        self.metadata.push((offset, self.pos - offset, name.into()));
        Ok(())
    }

    /// Ends the data section and writes the summary (schemas and channels in id order,
    /// statistics, chunk and metadata indexes, their offsets) and the footer; returns the
    /// writer.
    pub(crate) fn finish(mut self) -> io::Result<W> {
        self.close_all()?;
        let data_crc = self.crc.clone().finalize();
        self.record(op::DATA_END, &data_crc.to_le_bytes())?;
        let mut s = Summary {
            start: self.pos,
            bytes: Vec::new(),
            offsets: Vec::new(),
            group_start: 0,
        };
        for x in &self.schemas {
            s.record(op::SCHEMA, &x.body);
        }
        s.group(op::SCHEMA);
        for c in &self.channels {
            s.record(op::CHANNEL, &c.body);
        }
        s.group(op::CHANNEL);
        let bounds = self.bounds.unwrap_or((0, 0));
        let mut r = Fields::default();
        r.u64(self.counts.values().sum())
            .u16(self.schemas.len() as u16)
            .u32(self.channels.len() as u32)
            .u32(0)
            .u32(self.metadata.len() as u32)
            .u32(self.chunks.len() as u32)
            .u64(bounds.0)
            .u64(bounds.1)
            .int_map(&self.counts);
        s.record(op::STATISTICS, &r.0);
        s.group(op::STATISTICS);
        for c in &self.chunks {
            let mut r = Fields::default();
            r.u64(c.bounds.0)
                .u64(c.bounds.1)
                .u64(c.start)
                .u64(c.length)
                .int_map(&c.index_offsets)
                .u64(c.index_length)
                .str("lz4")
                .u64(c.compressed_size)
                .u64(c.uncompressed_size);
            s.record(op::CHUNK_INDEX, &r.0);
        }
        s.group(op::CHUNK_INDEX);
        for (offset, length, name) in &self.metadata {
            let mut r = Fields::default();
            r.u64(*offset).u64(*length).str(name);
            s.record(op::METADATA_INDEX, &r.0);
        }
        s.group(op::METADATA_INDEX);
        let offsets_start = s.start + s.bytes.len() as u64;
        let summary_start = if s.bytes.is_empty() { 0 } else { s.start };
        for (group, start, len) in std::mem::take(&mut s.offsets) {
            let mut r = Fields::default();
            r.0.push(group);
            r.u64(start).u64(len);
            s.record(op::SUMMARY_OFFSET, &r.0);
        }
        let mut tail = s.bytes;
        tail.extend_from_slice(&prefix(op::FOOTER, 20));
        tail.extend_from_slice(&summary_start.to_le_bytes());
        tail.extend_from_slice(&offsets_start.to_le_bytes());
        let crc = crc32fast::hash(&tail);
        tail.extend_from_slice(&crc.to_le_bytes());
        tail.extend_from_slice(mcap::MAGIC);
        self.out.write_all(&tail)?;
        self.out.flush()?;
        drop(self.packers.take());
        Ok(self.out)
    }
}

/// The summary section being built: its bytes, where it starts in the file, and the groups
/// of records written (opcode, start, length) for the summary offsets.
struct Summary {
    start: u64,
    bytes: Vec<u8>,
    offsets: Vec<(u8, u64, u64)>,
    group_start: usize,
}

impl Summary {
    fn record(&mut self, opcode: u8, body: &[u8]) {
        self.bytes.extend_from_slice(&prefix(opcode, body.len()));
        self.bytes.extend_from_slice(body);
    }

    /// Ends the group of `opcode` records written since the last: an offset record for it if
    /// it holds any (the crate leaves empty groups out).
    fn group(&mut self, opcode: u8) {
        let len = self.bytes.len() - self.group_start;
        if len > 0 {
            self.offsets
                .push((opcode, self.start + self.group_start as u64, len as u64));
        }
        self.group_start = self.bytes.len();
    }
}
