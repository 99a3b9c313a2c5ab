//! Helpers for the cross-process tests in `tests/tests/`: locating the built binaries and running
//! them. The binaries are built by the test command (`cargo build --workspace --bins` first), so a
//! test here runs exactly what a user runs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Whether the binaries under test read the fault hooks (`VFAUG_TEST_*`): only test builds
/// (debug assertions on) do, a release binary has none. A test of a hook returns early, saying
/// so, under `cargo test --release`.
pub fn has_test_hooks(test: &str) -> bool {
    if !cfg!(debug_assertions) {
        eprintln!("{test}: skipped, a release build has no VFAUG_TEST_* hooks");
    }
    cfg!(debug_assertions)
}

/// Path of a workspace binary in the same profile as this test (debug or release).
pub fn bin(name: &str) -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target"));
    let profile = if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    };
    let p = target.join(profile).join(name);
    assert!(
        p.exists(),
        "{} is missing: run `cargo build --workspace --bins` before the tests (see README)",
        p.display()
    );
    p
}

/// Runs `vfaug` with `args` and returns its output.
pub fn vfaug(args: &[&str]) -> Output {
    Command::new(bin("vfaug"))
        .args(args)
        .output()
        .expect("spawning vfaug")
}

/// The last stdout line that parses as a JSON object.
pub fn last_json(out: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .rev()
        .find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .unwrap_or_else(|| panic!("no JSON line in stdout:\n{text}\nstderr:\n{}", stderr(out)))
}

/// Standard error as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A fresh temporary directory under the target dir, removed on drop.
#[derive(Debug)]
pub struct TempDir(pub PathBuf);

impl TempDir {
    /// Creates `target/test-tmp/<name>-<pid>-<n>`.
    pub fn new(name: &str) -> Self {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let base = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/test-tmp");
        let p = base.join(format!(
            "{name}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("creating temp dir");
        Self(p)
    }

    /// A path inside the directory.
    pub fn join(&self, f: &str) -> PathBuf {
        self.0.join(f)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub use vfaug_worker::procs::{alive, children_named, cpu_ticks};

/// Sends a signal with the `kill` command.
pub fn signal(pid: u32, sig: &str) {
    let _ = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status();
}

/// Everything whose name holds `needle` (a run prefix `vfaug_<pid>_`): the independent
/// listing of [`vfaug_worker::leaks`], as strings.
pub fn run_files(needle: &str) -> Vec<String> {
    vfaug_worker::leaks::files_holding(needle)
        .into_iter()
        .map(|p| p.display().to_string())
        .collect()
}

pub use vfaug_worker::leaks::processes_holding;

/// Waits (up to 20 s) until `parent` has `n` live worker children; returns their pids.
pub fn wait_for_workers(parent: u32, n: usize) -> Vec<u32> {
    let t0 = std::time::Instant::now();
    let mut workers = Vec::new();
    while workers.len() < n && t0.elapsed() < std::time::Duration::from_secs(20) {
        workers = children_named(parent, "vfaug-worker");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    workers
}

/// A Python with the `mcap` and `mcap-ros2-support` packages: `VFAUG_PYTHON`, else the venv
/// `.ci/run` makes at `target/py`. `None` when neither exists (CI always sets `VFAUG_PYTHON`).
pub fn python_with_mcap() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("VFAUG_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/py/bin/python");
    p.exists().then_some(p)
}

/// The temporaries (`*.tmp`, vfaug's in-progress outputs) directly in `dir`; none if `dir` is
/// missing.
pub fn temporaries(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .map(|e| e.path())
        .collect()
}

/// Whether `out` holds a dataset's temporary (`.dataset.mcap.PID.tmp`): a run's writer has
/// started there and not yet renamed its file into place.
pub fn has_dataset_temporary(out: &Path) -> bool {
    temporaries(out).iter().any(|t| {
        t.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with(".dataset.mcap."))
    })
}

/// Waits (up to 60 s) until `out` holds the dataset's temporary (`.dataset.mcap.PID.tmp`) of
/// the run `pid`, that is until its writer has started; false if it never appeared or the run
/// ended first. A fault test that waits a fixed time instead outlives a fast run (0.5 s here
/// once): its signal then hits nothing. Any entry of `out` is not enough either: the output
/// check's write probe (`.vfaug-write-test.PID`) comes and goes before the pool starts.
pub fn wait_for_dataset_temporary(out: &Path, pid: u32) -> bool {
    let t0 = std::time::Instant::now();
    loop {
        if has_dataset_temporary(out) {
            return true;
        }
        if t0.elapsed().as_secs() >= 60 || !alive(pid) {
            return false;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// A path as `&str` for an argument list (the test directories are UTF-8).
pub fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Runs `vfaug` with `args`, asserts it succeeded, and returns its JSON summary.
pub fn run_ok(args: &[&str]) -> serde_json::Value {
    let o = vfaug(args);
    assert!(o.status.success(), "vfaug {args:?} failed:\n{}", stderr(&o));
    last_json(&o)
}

/// Writes `text` to `dir/name` (under a temporary name first: tests of one binary may share the
/// file) and returns its path.
pub fn write_config(dir: &TempDir, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    let tmp = dir.join(&format!(".{name}.{}.tmp", std::process::id()));
    std::fs::write(&tmp, text).expect("write the config");
    std::fs::rename(&tmp, &p).expect("rename the config");
    p
}

/// The arguments of `vfaug generate --seed SEED --config CONFIG --out OUT --json -q EXTRA..`,
/// the one way the tests run the main job.
pub fn generate_args(config: &Path, out: &Path, seed: &str, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = [
        "generate",
        "--seed",
        seed,
        "--config",
        path_str(config),
        "--out",
        path_str(out),
        "--json",
        "-q",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

/// Runs [`generate_args`] and returns the JSON summary (the run must succeed).
pub fn generate_json(config: &Path, out: &Path, seed: &str, extra: &[&str]) -> serde_json::Value {
    let a = generate_args(config, out, seed, extra);
    run_ok(&a.iter().map(String::as_str).collect::<Vec<_>>())
}

/// Copies the files of `src` (not recursively) into `dst`, creating it.
pub fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).expect("mkdir");
    for e in std::fs::read_dir(src).expect("read_dir").flatten() {
        std::fs::copy(e.path(), dst.join(e.file_name())).expect("copy");
    }
}

/// Runs `vfaug generate` with the TOML `config` into `dir/g` and returns `dir/g/dataset.mcap`.
pub fn generate_small(dir: &TempDir, config: &str) -> PathBuf {
    let cfg = write_config(dir, "c.toml", config);
    let out = dir.join("g");
    let g = vfaug(&[
        "generate",
        "--config",
        path_str(&cfg),
        "--out",
        path_str(&out),
        "-q",
    ]);
    assert!(g.status.success(), "{}", stderr(&g));
    out.join("dataset.mcap")
}

/// Runs the Python check `tests/py/<script>` with `args` and returns its last JSON line; panics
/// with its output when it fails (`what` says which check).
pub fn python_check(py: &Path, script: &str, args: &[&Path], what: &str) -> serde_json::Value {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("py")
        .join(script);
    let r = Command::new(py)
        .arg(&path)
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        r.status.success(),
        "{what}: {}\n{}",
        stderr(&r),
        String::from_utf8_lossy(&r.stdout)
    );
    last_json(&r)
}
