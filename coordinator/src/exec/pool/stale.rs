//! What runs whose coordinator died left behind — their /dev/shm and iceoryx2 files, per-node
//! folders and configuration copies — and iceoryx2's clean-up of dead nodes, guarded against the
//! segments a dead worker left unsized.

use iceoryx2::prelude::*;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Duration;
use vfaug_worker::ipc::{self, Ipc};

/// An empty segment older than this is one whose creator died or stopped: creating and sizing
/// one takes microseconds.
pub(super) const UNSIZED_SEGMENT_AGE: Duration = Duration::from_secs(1);

/// The run prefix `vfaug_<coordinator pid>_<tag>_` a file name starts with, if that coordinator
/// is no longer running.
fn dead_run_prefix(name: &str) -> Option<String> {
    let mut parts = name.strip_prefix("vfaug_")?.splitn(3, '_');
    let (pid, tag) = (parts.next()?.parse::<u32>().ok()?, parts.next()?);
    (!std::path::Path::new(&format!("/proc/{pid}")).exists()).then(|| format!("vfaug_{pid}_{tag}_"))
}

/// What earlier runs whose coordinator is dead left behind.
#[derive(Debug, Default)]
pub struct Stale {
    /// The dead runs' prefixes (`vfaug_<pid>_<tag>_`).
    pub prefixes: BTreeSet<String>,
    /// Their files in /dev/shm and under iceoryx2's root, per-node folders included.
    pub files: Vec<PathBuf>,
    /// Configuration copies (`<prefix>config.toml` in the temp directory) of versions that
    /// passed the configuration in a file; it now goes through the worker's stdin.
    pub configs: Vec<PathBuf>,
    /// iceoryx2 node folders left empty for a minute or more.
    pub empty_node_dirs: Vec<PathBuf>,
}

/// Lists what [`clean_stale_runs`] would remove.
pub fn stale_runs() -> Stale {
    let mut s = Stale::default();
    s.files = ipc::files_in_run_dirs(|name| match dead_run_prefix(name) {
        Some(p) => {
            s.prefixes.insert(p);
            true
        }
        None => false,
    });
    if let Ok(rd) = std::fs::read_dir(std::env::temp_dir()) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if dead_run_prefix(&name).is_some_and(|p| name == format!("{p}config.toml")) {
                s.configs.push(e.path());
            }
        }
    }
    s.empty_node_dirs = ipc::empty_node_dirs(Duration::from_secs(60));
    s
}

/// Removes the /dev/shm and iceoryx2 files (and emptied node folders) of earlier runs whose
/// coordinator is dead, and their configuration copies; returns what it found.
pub fn clean_stale_runs() -> Stale {
    let s = stale_runs();
    for p in &s.prefixes {
        ipc::remove_run_files(p);
    }
    for c in &s.configs {
        let _ = std::fs::remove_file(c);
    }
    for d in &s.empty_node_dirs {
        // Fails, as it should, if a node has put a file there since.
        let _ = std::fs::remove_dir(d);
    }
    s
}

/// iceoryx2's clean-up of dead nodes, which in 0.10 waits without a timeout on a segment its
/// creator left unsized (a worker killed, or stopped, between creating and sizing it) until the
/// file is gone. Such segments of the run older than `age` are removed before and for as long as
/// the clean-up runs: one younger than `age` at the start, whose creator had been stopped by
/// `vfaug stress`, hung the stress run for good.
pub(super) fn cleanup_dead_nodes(node: &Node<Ipc>, prefix: &str, age: Duration) {
    ipc::remove_unsized_segments(prefix, age);
    let done = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|s| {
        s.spawn(|| {
            while !done.load(std::sync::atomic::Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(100));
                ipc::remove_unsized_segments(prefix, age);
            }
        });
        let _ = node.try_cleanup_dead_nodes();
        done.store(true, std::sync::atomic::Ordering::Relaxed);
    });
}
