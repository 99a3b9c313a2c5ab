//! Output files: refusing to clobber, checksums.

use std::path::Path;

/// Fails unless `path` can be written: it must not exist (unless `force`), its directory is
/// created if missing, and a file can be created in that directory — so a read-only or
/// unwritable directory is reported before any work is done, not when the output is written.
pub fn check_writable(path: &Path, force: bool) -> crate::Result<()> {
    if path.exists() && !force {
        crate::bail!(
            "{} already exists; pass --force to replace it",
            path.display()
        );
    }
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if let Some(file) = dir.ancestors().find(|a| a.exists() && !a.is_dir()) {
        crate::bail!(
            "{} is a file, not a directory: the output {} needs a directory there",
            file.display(),
            path.display()
        );
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| crate::err!("cannot create directory {}: {e}", dir.display()))?;
    check_dir_writable(dir)
}

/// Bytes an unprivileged process may still write on the filesystem holding `path`.
pub fn free_bytes(path: &std::path::Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).ok()?;
    // SAFETY: `c` is a valid NUL-terminated path and `st` a zeroed out-parameter.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return None;
    }
    Some(st.f_bavail.saturating_mul(st.f_frsize))
}

/// Bytes as KiB, MiB or GiB.
pub fn human(b: u64) -> String {
    let f = b as f64;
    if b < 1 << 20 {
        format!("{:.0} KiB", f / 1024.0)
    } else if b < 1 << 30 {
        format!("{:.1} MiB", f / (1u64 << 20) as f64)
    } else {
        format!("{:.1} GiB", f / (1u64 << 30) as f64)
    }
}

/// Refuses to start writing `what` (about `need` bytes at most) into `dir` when its filesystem
/// has less free: a clear error up front rather than ENOSPC part-way through.
pub fn check_space(dir: &Path, need: u64, what: &str) -> crate::Result<()> {
    let Some(free) = free_bytes(dir) else {
        return Ok(());
    };
    if need > free {
        crate::bail!(
            "disk space: {} has {} free, {what} needs up to {}; free space there or choose \
             another --out",
            dir.display(),
            human(free),
            human(need)
        );
    }
    Ok(())
}

/// Fails unless a file can be created in the existing directory `dir` (probed with a hidden
/// file that is removed again).
pub fn check_dir_writable(dir: &Path) -> crate::Result<()> {
    let probe = dir.join(format!(".vfaug-write-test.{}", std::process::id()));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(f) => {
            drop(f);
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        // A probe left by an earlier run of this pid: the directory is writable.
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => crate::bail!(
            "cannot write to the output directory {}: {e}",
            dir.display()
        ),
    }
}

/// This process's peak resident set size (VmHWM, KiB), where /proc has it.
pub fn peak_rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// Removes a scratch directory when dropped: on success, on an error and on a panic alike.
#[derive(Debug)]
pub struct RemoveDirOnDrop(pub std::path::PathBuf);

impl Drop for RemoveDirOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The directories a command creates for its output, removed again (while still empty) when it
/// fails: a failed run leaves nothing behind, not even an empty `--out`. Taken before the
/// output checks create them; [`Self::keep`] once the output is written.
#[derive(Debug)]
pub struct NewDirs {
    /// Created by this command, innermost first.
    made: Vec<std::path::PathBuf>,
}

impl NewDirs {
    /// Records which of `dir` and its ancestors do not exist yet.
    pub fn of(dir: &Path) -> Self {
        let made = dir
            .ancestors()
            .filter(|a| !a.as_os_str().is_empty())
            .take_while(|a| !a.exists())
            .map(Path::to_path_buf)
            .collect();
        Self { made }
    }

    /// The command succeeded: keep them.
    pub fn keep(mut self) {
        self.made.clear();
    }
}

impl Drop for NewDirs {
    fn drop(&mut self) {
        // `remove_dir` only removes an empty directory: anything another process put there stays.
        for d in &self.made {
            if std::fs::remove_dir(d).is_err() {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn new_dirs_removes_only_what_it_made_and_only_while_empty() {
        let base = std::env::temp_dir().join(format!("vfaug-newdirs-{}", std::process::id()));
        std::fs::create_dir_all(&base).expect("base");
        let out = base.join("a").join("b");
        let g = NewDirs::of(&out);
        std::fs::create_dir_all(&out).expect("out");
        drop(g);
        assert!(!base.join("a").exists(), "both made, both removed");
        assert!(base.exists(), "an existing parent stays");
        let g = NewDirs::of(&out);
        std::fs::create_dir_all(&out).expect("out");
        std::fs::write(out.join("f"), b"x").expect("file");
        drop(g);
        assert!(
            out.join("f").exists(),
            "a directory with something in it stays"
        );
        let out2 = base.join("c");
        let g = NewDirs::of(&out2);
        std::fs::create_dir_all(&out2).expect("out2");
        g.keep();
        assert!(out2.exists(), "kept on success");
        std::fs::remove_dir_all(&base).expect("clean");
    }
}
