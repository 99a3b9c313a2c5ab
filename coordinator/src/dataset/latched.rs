//! The file under the dataset's MCAP writer: it latches the first I/O error, hashes the bytes
//! as they pass and starts their writeback to the disk as the file grows.

use std::fs::File;
use std::io::BufWriter;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// The first I/O error under an MCAP writer, shared between the writer's sink (maybe on the
/// writer thread) and its owner. Once set it stays set, after its error has been taken, so the
/// file takes no more writes.
#[derive(Debug, Default, Clone)]
pub(super) struct Failure {
    error: Arc<Mutex<Option<std::io::Error>>>,
    failed: Arc<AtomicBool>,
}

impl Failure {
    pub(super) fn set(&self, e: std::io::Error) {
        let mut g = self.error.lock().unwrap_or_else(|p| p.into_inner());
        if !self.failed.swap(true, Ordering::Relaxed) {
            *g = Some(e);
        }
    }

    pub(super) fn is_set(&self) -> bool {
        self.failed.load(Ordering::Relaxed)
    }

    pub(super) fn take(&self) -> Option<std::io::Error> {
        self.error.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
}

/// The file under the MCAP writer: its first error is latched into a [`Failure`] and every
/// later write is discarded, so the writer finishes into nothing and its owner reports the
/// first error, naming the file (the temporary is removed).
///
/// Why: a disk that fills at the dataset's first bytes crashed `generate` in mcap 0.24's writer
/// (`full_disk_at_the_first_bytes_of_the_dataset`); one error, reported once, at the file.
///
/// It also hashes the bytes as they pass (nothing seeks or rewrites), so the finished file is
/// not read back to be hashed.
///
/// And it starts the kernel's writeback every [`WRITEBACK_EVERY`] bytes (`sync_file_range`,
/// which does not wait for the disk), so the `fsync` at the end waits for the last few
/// megabytes, not the whole file: on the default job's 20 MB that fsync took 4.5 ms, 0.45 % of a
/// pool(2) run's wall time, with the run's own cores idle; on a dataset 100 times larger it
/// would be seconds.
pub(super) struct Latched {
    inner: BufWriter<File>,
    failure: Failure,
    hasher: sha2::Sha256,
    /// Bytes taken so far, and the end of the last range whose writeback was started.
    taken: u64,
    written_back: u64,
}

/// Bytes of the file between two starts of its writeback.
const WRITEBACK_EVERY: u64 = 4 << 20;

impl Latched {
    pub(super) fn new(file: File, failure: &Failure) -> Self {
        Self {
            inner: BufWriter::new(file),
            failure: failure.clone(),
            hasher: sha2::Digest::new(),
            taken: 0,
            written_back: 0,
        }
    }

    /// The file, flushed, and the SHA-256 of everything written to it (hex).
    pub(super) fn into_file(self) -> std::io::Result<(File, String)> {
        let sha = crate::util::hash::hex(&sha2::Digest::finalize(self.hasher));
        let file = self.inner.into_inner().map_err(|e| e.into_error())?;
        Ok((file, sha))
    }

    /// Starts the writeback of the bytes already on the file (not those still in the buffer)
    /// once [`WRITEBACK_EVERY`] have come since the last start. Its errors are left to the
    /// `fsync` at the end, which reports them.
    fn write_back(&mut self) {
        let on_file = self.taken - self.inner.buffer().len() as u64;
        if on_file < self.written_back + WRITEBACK_EVERY {
            return;
        }
        #[cfg(target_os = "linux")]
        {
            use std::os::fd::AsRawFd;
            let (from, len) = (
                self.written_back as libc::off64_t,
                on_file - self.written_back,
            );
            // SAFETY: sync_file_range(2) takes an open descriptor and integers, and touches no
            // memory of this process.
            unsafe {
                libc::sync_file_range(
                    self.inner.get_ref().as_raw_fd(),
                    from,
                    len as libc::off64_t,
                    libc::SYNC_FILE_RANGE_WRITE,
                );
            }
        }
        self.written_back = on_file;
    }

    fn failed(&self) -> bool {
        self.failure.is_set()
    }
}

impl std::io::Write for Latched {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if !self.failed() {
            match self.inner.write(buf) {
                Ok(n) => {
                    sha2::Digest::update(&mut self.hasher, &buf[..n]);
                    self.taken += n as u64;
                    self.write_back();
                    return Ok(n);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => return Err(e),
                Err(e) => self.failure.set(e),
            }
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if !self.failed()
            && let Err(e) = self.inner.flush()
        {
            self.failure.set(e);
        }
        Ok(())
    }
}
