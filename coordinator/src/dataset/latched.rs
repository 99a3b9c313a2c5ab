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
/// megabytes, not the whole file: the kernel may hold a whole dataset as dirty pages (here for
/// 600 s, up to 2.4 GB), and on the default job's 15 MB the final fsync took 4.5 ms without and
/// 2.4 ms with; 150 MB written at a generator's pace, 20–26 ms without and 1 ms with. The call
/// can still block while the device's request queue is full; it runs where the file is
/// written (on a pool the writer thread, in-process the loop).
pub(super) struct Latched {
    inner: BufWriter<File>,
    failure: Failure,
    hasher: sha2::Sha256,
    /// Bytes taken so far (on the file or in the buffer).
    taken: u64,
    /// The end of the last range whose writeback was started.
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// Writes of every size (below and above the buffer's 8 KiB, which bypass it) start the
    /// writeback in steps of at least [`WRITEBACK_EVERY`], never past the bytes on the file, and
    /// the file and its hash are the bytes written.
    #[test]
    fn writeback_follows_the_bytes_on_the_file_and_changes_none() {
        let dir = std::env::temp_dir().join(format!("vfaug-latched-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("f.bin");
        let file = File::create(&path).expect("create");
        let mut w = Latched::new(file, &Failure::default());
        let mut all = Vec::new();
        let mut starts = vec![0u64];
        let mut rng = 1u64;
        while all.len() < (4 * WRITEBACK_EVERY) as usize {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let n = [1usize, 100, 5000, 8191, 8192, 20000, 300_000][(rng >> 33) as usize % 7];
            let chunk: Vec<u8> = (0..n).map(|i| (i as u64 ^ rng) as u8).collect();
            w.write_all(&chunk).expect("write");
            all.extend_from_slice(&chunk);
            let on_file = std::fs::metadata(&path).expect("stat").len();
            assert!(
                w.written_back <= on_file,
                "{} past {on_file}",
                w.written_back
            );
            if w.written_back != *starts.last().expect("a start") {
                starts.push(w.written_back);
            }
        }
        assert!(
            starts.len() >= 4,
            "writeback started {} times",
            starts.len() - 1
        );
        for pair in starts.windows(2) {
            assert!(pair[1] >= pair[0] + WRITEBACK_EVERY, "{starts:?}");
        }
        let (file, sha) = w.into_file().expect("flush");
        drop(file);
        assert_eq!(std::fs::read(&path).expect("read"), all);
        assert_eq!(sha, crate::util::hash::sha256_hex(&all));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
