//! What a run left behind, listed on its own terms: every file whose name holds a run's prefix
//! in /dev/shm, anywhere under iceoryx2's root and in the temp dir, and every process whose
//! command line holds it. Leak checks (`vfaug stress`, the tests) use this, never the clean-up's
//! own listing ([`crate::ipc::files_in_run_dirs`]): a check that shares the clean-up's listing
//! cannot see what the clean-up misses, which is how iceoryx2's per-node folders piled up
//! unseen.

use std::path::{Path, PathBuf};

/// iceoryx2's root: its services, nodes and per-node folders, at most this deep.
const ICEORYX2_ROOT: &str = "/tmp/iceoryx2";
const ROOT_DEPTH: usize = 4;

/// Every file or folder whose name holds `needle`.
pub fn files_holding(needle: &str) -> Vec<PathBuf> {
    fn walk(dir: &Path, needle: &str, depth: usize, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().contains(needle) {
                out.push(p.clone());
            }
            if depth > 0 && e.file_type().is_ok_and(|t| t.is_dir()) {
                walk(&p, needle, depth - 1, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(Path::new("/dev/shm"), needle, 0, &mut out);
    walk(Path::new(ICEORYX2_ROOT), needle, ROOT_DEPTH, &mut out);
    walk(&std::env::temp_dir(), needle, 0, &mut out);
    out
}

/// Processes whose command line holds `needle` (a run's prefix is on each of its workers').
pub fn processes_holding(needle: &str) -> Vec<u32> {
    let me = std::process::id();
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if pid == me {
            continue;
        }
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline"))
            && String::from_utf8_lossy(&cmd).contains(needle)
        {
            out.push(pid);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_nested_in_a_node_folder_are_listed() {
        let needle = format!("vfaug_leaktest_{}_", std::process::id());
        let dir = Path::new(ICEORYX2_ROOT)
            .join("nodes")
            .join(format!("leaktest{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("mkdir");
        let f = dir.join(format!("{needle}x.details"));
        std::fs::write(&f, b"x").expect("write");
        let found = files_holding(&needle);
        let _ = std::fs::remove_file(&f);
        let _ = std::fs::remove_dir(&dir);
        assert_eq!(found, vec![f]);
        assert!(files_holding(&needle).is_empty());
    }
}
