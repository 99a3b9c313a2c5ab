//! The MCAP writer on the caller's thread or on a thread of its own.
//!
//! Why a thread: on a pool, the coordinator's loop thread takes the workers' results, merges them
//! in canonical order and writes the file, and a loop that does all of it keeps up with about 17
//! workers (8 with cameras). About half of its time is the writer's: LZ4, its content checksum,
//! the chunk CRC, the file's SHA-256 and the writes themselves. Piped, the loop encodes the
//! messages and hands them over a megabyte at a time; the writer thread makes the same calls on
//! the MCAP writer in the same order, so the file's bytes do not change, and that writer
//! compresses the chunks on threads of their own (`chunks`).
//!
//! In-process stays inline: it is the one-core reference the pool's scaling is measured against.

use crate::Context;
use crate::dataset::chunks::McapOut;
use mcap::records::MessageHeader;
use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

/// Batches in flight to the writer thread: enough to ride out one slow chunk write, and a
/// bound on the memory (a batch is about [`BATCH_BYTES`]).
const IN_FLIGHT: usize = 4;

/// A batch is sent once it holds this much. Sent an episode at a time (30–50 kB without
/// cameras), the writer thread woke about 600 times in a 3 s run of the main job on 2 workers,
/// each time taking a core from a worker (`perf record -e sched:sched_switch`).
pub(crate) const BATCH_BYTES: usize = 1 << 20;

/// Messages for the writer thread: their bytes back to back and, for each, its header and the
/// end of its bytes.
#[derive(Default)]
struct Batch {
    bytes: Vec<u8>,
    msgs: Vec<(MessageHeader, usize)>,
}

/// What the writer thread returns: the writer (to finish the file on the caller's thread) and the
/// thread's CPU time (s).
type Joined<W> = std::io::Result<(McapOut<W>, Option<f64>)>;

/// The mcap writer, inline or piped to a thread.
pub(crate) struct Sink<W: Write + Send + 'static> {
    /// The writer while it is inline.
    inline: Option<McapOut<W>>,
    /// The writer thread, once piped.
    piped: Option<Pipe<W>>,
}

/// The writer thread and the batch being filled for it.
struct Pipe<W: Write + Send + 'static> {
    /// `None` once closed.
    tx: Option<SyncSender<Batch>>,
    /// `None` once joined.
    thread: Option<JoinHandle<Joined<W>>>,
    batch: Batch,
    /// A batch is sent once it holds this many bytes.
    batch_bytes: usize,
    /// Set when the file is abandoned (an error, an interrupt): the thread stops at the next
    /// batch instead of writing the queued ones.
    cancel: Arc<AtomicBool>,
}

impl<W: Write + Send + 'static> Sink<W> {
    /// A sink that writes on the caller's thread.
    pub(crate) fn inline(w: McapOut<W>) -> Self {
        Self {
            inline: Some(w),
            piped: None,
        }
    }

    /// The writer while it is inline.
    pub(crate) fn writer_mut(&mut self) -> Option<&mut McapOut<W>> {
        self.inline.as_mut()
    }

    /// Moves the writer to a thread of its own (a no-op when it is there already), sending it
    /// the messages `batch_bytes` at a time.
    pub(crate) fn pipe(&mut self, batch_bytes: usize) -> std::io::Result<()> {
        let Some(w) = self.inline.take() else {
            return Ok(());
        };
        let (tx, rx) = sync_channel(IN_FLIGHT);
        let cancel = Arc::new(AtomicBool::new(false));
        let stop = Arc::clone(&cancel);
        // On a failed spawn the writer is gone with the closure: the dataset fails, and its
        // owner removes the temporary.
        let thread = std::thread::Builder::new()
            .name("vfaug-writer".into())
            .spawn(move || drain(w, rx, &stop))?;
        self.piped = Some(Pipe {
            tx: Some(tx),
            thread: Some(thread),
            batch: Batch::default(),
            batch_bytes,
            cancel,
        });
        Ok(())
    }

    /// Writes one message (piped: queues it).
    pub(crate) fn write(&mut self, header: &MessageHeader, data: &[u8]) -> crate::Result<()> {
        if let Some(w) = &mut self.inline {
            return Ok(w.write_to_known_channel(header, data)?);
        }
        let p = self.piped.as_mut().context("the dataset writer is gone")?;
        p.batch.bytes.extend_from_slice(data);
        p.batch.msgs.push((*header, p.batch.bytes.len()));
        if p.batch.bytes.len() >= p.batch_bytes {
            p.send()?;
        }
        Ok(())
    }

    /// Everything written; returns the writer and, piped, the writer thread's CPU time (s).
    pub(crate) fn into_writer(mut self) -> crate::Result<(McapOut<W>, Option<f64>)> {
        if let Some(w) = self.inline.take() {
            return Ok((w, None));
        }
        let mut p = self.piped.take().context("the dataset writer is gone")?;
        p.send()?;
        p.join()?.context("the dataset writer thread is gone")
    }
}

impl<W: Write + Send + 'static> Pipe<W> {
    fn send(&mut self) -> crate::Result<()> {
        if self.batch.msgs.is_empty() {
            return Ok(());
        }
        let b = std::mem::take(&mut self.batch);
        if self.tx.as_ref().is_some_and(|tx| tx.send(b).is_ok()) {
            return Ok(());
        }
        // The thread stopped at an error: that error, not the closed channel, is the failure.
        self.join()?;
        Err(crate::err!("the dataset writer thread stopped"))
    }

    /// Closes the channel and waits for the thread: its writer and CPU time, `None` when joined
    /// already.
    fn join(&mut self) -> crate::Result<Option<(McapOut<W>, Option<f64>)>> {
        drop(self.tx.take());
        let Some(t) = self.thread.take() else {
            return Ok(None);
        };
        match t.join() {
            Ok(r) => Ok(Some(r?)),
            Err(_) => Err(crate::err!("the dataset writer thread panicked")),
        }
    }
}

impl<W: Write + Send + 'static> Drop for Pipe<W> {
    fn drop(&mut self) {
        // Unfinished (an error upstream): the thread drops its writer before the dataset's owner
        // removes the temporary file, without writing what is still queued.
        self.cancel.store(true, Ordering::Relaxed);
        let _ = self.join();
    }
}

/// The writer thread: the messages in the order sent, then the writer back.
fn drain<W: Write>(mut w: McapOut<W>, rx: Receiver<Batch>, cancel: &AtomicBool) -> Joined<W> {
    for b in rx {
        if cancel.load(Ordering::Relaxed) {
            break;
        }
        let mut start = 0;
        for (header, end) in &b.msgs {
            w.write_to_known_channel(header, &b.bytes[start..*end])?;
            start = *end;
        }
    }
    Ok((w, crate::util::cpu::thread_seconds()))
}
