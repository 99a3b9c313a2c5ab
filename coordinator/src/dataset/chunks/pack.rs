//! A chunk's records as the crate writes them into its compressor, and the threads that compress
//! chunks: each its own LZ4 frame, fed the crate's writes again, handed back by sequence number.

use std::collections::BTreeMap;
use std::io::{self, Write};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// The open chunk: its records uncompressed and the writes they were made in.
#[derive(Default)]
pub(super) struct Open {
    pub(super) bytes: Vec<u8>,
    /// The length of each write the crate makes into its compressor, in order.
    pub(super) writes: Vec<usize>,
    /// The chunk's first and last message time.
    pub(super) bounds: Option<(u64, u64)>,
    /// Per channel: each message's time and offset in the chunk.
    pub(super) indexes: BTreeMap<u16, Vec<(u64, u64)>>,
}

impl Open {
    pub(super) fn put(&mut self, b: &[u8]) {
        // An empty write never reaches the compressor.
        if !b.is_empty() {
            self.bytes.extend_from_slice(b);
            self.writes.push(b.len());
        }
    }

    /// A record as the crate writes it into a chunk: its opcode and length, then `parts`.
    pub(super) fn record(&mut self, opcode: u8, parts: &[&[u8]]) {
        let len: usize = parts.iter().map(|p| p.len()).sum();
        self.put(&[opcode]);
        self.put(&(len as u64).to_le_bytes());
        for p in parts {
            self.put(p);
        }
    }
}

/// A chunk compressed.
pub(super) struct Packed {
    pub(super) bounds: Option<(u64, u64)>,
    pub(super) indexes: BTreeMap<u16, Vec<(u64, u64)>>,
    pub(super) uncompressed_size: u64,
    pub(super) uncompressed_crc: u32,
    pub(super) data: Vec<u8>,
}

/// Compresses a chunk: an LZ4 frame as the crate makes it (default level and blocks, no block
/// checksum), fed in the crate's writes.
pub(super) fn pack(open: Open) -> io::Result<Packed> {
    let mut enc = lz4::EncoderBuilder::new()
        .level(0)
        .block_checksum(lz4::liblz4::BlockChecksum::NoBlockChecksum)
        .build(Vec::with_capacity(open.bytes.len() / 2))?;
    let mut at = 0;
    for &n in &open.writes {
        let end = at + n;
        enc.write_all(&open.bytes[at..end])?;
        at = end;
    }
    let (data, r) = enc.finish();
    r?;
    Ok(Packed {
        bounds: open.bounds,
        indexes: open.indexes,
        uncompressed_size: open.bytes.len() as u64,
        uncompressed_crc: crc32fast::hash(&open.bytes),
        data,
    })
}

/// The threads that compress chunks, and the chunks sent to them not yet written.
pub(super) struct Packers {
    jobs: Option<Sender<(u64, Open)>>,
    done: Receiver<(u64, io::Result<Packed>)>,
    threads: Vec<JoinHandle<()>>,
    /// Chunks sent, and of them the next to write.
    sent: u64,
    next: u64,
    /// Chunks back before their turn.
    early: BTreeMap<u64, io::Result<Packed>>,
}

impl Packers {
    pub(super) fn start(n: usize) -> io::Result<Self> {
        let (jobs, rx) = channel::<(u64, Open)>();
        let (tx, done) = channel();
        let rx = Arc::new(Mutex::new(rx));
        let mut threads = Vec::with_capacity(n);
        for _ in 0..n {
            let (rx, tx) = (Arc::clone(&rx), tx.clone());
            threads.push(std::thread::Builder::new().name("vfaug-lz4".into()).spawn(
                move || {
                    loop {
                        // The lock is held only while waiting for a job, not compressing it.
                        let job = rx.lock().unwrap_or_else(|p| p.into_inner()).recv();
                        let Ok((id, open)) = job else { return };
                        // A panic would leave its chunk's turn unanswered and the writer
                        // waiting: it comes back as that chunk's error instead.
                        let packed = std::panic::catch_unwind(|| pack(open)).unwrap_or_else(|_| {
                            Err(io::Error::other("compressing a chunk panicked"))
                        });
                        if tx.send((id, packed)).is_err() {
                            return;
                        }
                    }
                },
            )?);
        }
        Ok(Self {
            jobs: Some(jobs),
            done,
            threads,
            sent: 0,
            next: 0,
            early: BTreeMap::new(),
        })
    }

    pub(super) fn send(&mut self, open: Open) -> io::Result<()> {
        let gone = || io::Error::other("the chunk compression threads are gone");
        let jobs = self.jobs.as_ref().ok_or_else(gone)?;
        jobs.send((self.sent, open)).map_err(|_| gone())?;
        self.sent += 1;
        Ok(())
    }

    /// The next chunk in order: waits for it if `wait`, else only if it is back already.
    pub(super) fn next(&mut self, wait: bool) -> io::Result<Option<Packed>> {
        if self.next == self.sent {
            return Ok(None);
        }
        loop {
            if let Some(r) = self.early.remove(&self.next) {
                self.next += 1;
                return r.map(Some);
            }
            let got = if wait {
                self.done.recv().ok()
            } else {
                match self.done.try_recv() {
                    Ok(g) => Some(g),
                    Err(std::sync::mpsc::TryRecvError::Empty) => return Ok(None),
                    Err(std::sync::mpsc::TryRecvError::Disconnected) => None,
                }
            };
            let (id, r) = got.ok_or_else(|| io::Error::other("a chunk compression thread died"))?;
            self.early.insert(id, r);
        }
    }

    pub(super) fn in_flight(&self) -> usize {
        (self.sent - self.next) as usize
    }
}

impl Drop for Packers {
    fn drop(&mut self) {
        drop(self.jobs.take());
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
