//! What every bad-input family shares: running `vfaug` with a timeout, asserting a clean failure
//! that names the problem, snapshots of a directory to prove nothing was clobbered, corruptions,
//! and the valid fixtures made once per test binary.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::Duration;
use vfaug_tests::{TempDir, bin, stderr};

/// The smallest datasets: 2 demonstrations, 2 rollouts.
pub(crate) const TINY: &str = "[dataset]\ndemos = 2\nrollouts = 2\nrnd_demos = 2\n";

/// A run that takes longer than this is killed and fails the test (a hang is a bug too).
pub(crate) const TIMEOUT: Duration = Duration::from_secs(300);

pub(crate) use vfaug_tests::path_str as s;

/// Runs `vfaug` with `args` and the extra environment `env`; returns its output and pid.
pub(crate) fn run_env(args: &[&str], env: &[(&str, &str)]) -> (Output, u32) {
    let child = Command::new(bin("vfaug"))
        .args(args)
        .envs(env.iter().copied())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning vfaug");
    let pid = child.id();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(TIMEOUT) {
        Ok(out) => (out.expect("waiting for vfaug"), pid),
        Err(_) => {
            vfaug_tests::signal(pid, "KILL");
            panic!("vfaug {args:?} did not finish within {TIMEOUT:?}");
        }
    }
}

pub(crate) fn run(args: &[&str]) -> Output {
    run_env(args, &[]).0
}

/// Asserts a clean failure: exit code `code` (2 for configuration errors, 1 otherwise), no
/// panic, and every one of `words` in stderr. Returns stderr.
pub(crate) fn fails(out: &Output, code: i32, words: &[&str]) -> String {
    let err = stderr(out);
    assert_eq!(
        out.status.code(),
        Some(code),
        "exit status {:?}, wanted {code}; stderr:\n{err}",
        out.status
    );
    assert!(
        !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
        "a panic instead of an error:\n{err}"
    );
    assert!(err.contains("error: "), "no error line:\n{err}");
    for w in words {
        assert!(err.contains(w), "stderr should contain {w:?}:\n{err}");
    }
    err
}

/// Every file and directory under `dir` (relative path → bytes, `None` for a directory).
pub(crate) fn tree(dir: &Path) -> BTreeMap<String, Option<Vec<u8>>> {
    fn walk(root: &Path, at: &Path, out: &mut BTreeMap<String, Option<Vec<u8>>>) {
        let Ok(rd) = std::fs::read_dir(at) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            let rel = p
                .strip_prefix(root)
                .expect("under root")
                .display()
                .to_string();
            if p.is_dir() {
                out.insert(rel, None);
                walk(root, &p, out);
            } else {
                out.insert(rel, Some(std::fs::read(&p).expect("reading a file")));
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// Asserts that `dir` holds exactly what it held before (same files, same bytes, nothing new).
pub(crate) fn unchanged(dir: &Path, before: &BTreeMap<String, Option<Vec<u8>>>) {
    let now = tree(dir);
    let names = |t: &BTreeMap<String, Option<Vec<u8>>>| t.keys().cloned().collect::<Vec<_>>();
    assert_eq!(
        names(&now),
        names(before),
        "files under {} changed",
        dir.display()
    );
    for (k, v) in before {
        assert!(now.get(k) == Some(v), "{k} was modified");
    }
}

/// Writes the TOML `text` to `dir/name` and returns its path.
pub(crate) fn config(dir: &TempDir, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("writing a config");
    p
}

/// Flips one bit of the byte at `at` (a fraction of the length) of a copy of `src`.
pub(crate) fn flipped(src: &Path, dst: &Path, at: f64) {
    let n = std::fs::metadata(src).expect("stat").len() as usize;
    flipped_at(src, dst, ((n as f64 * at) as usize).min(n - 1));
}

/// Flips one bit of byte `i` of a copy of `src`.
pub(crate) fn flipped_at(src: &Path, dst: &Path, i: usize) {
    let mut b = std::fs::read(src).expect("reading");
    b[i] ^= 0x01;
    std::fs::write(dst, b).expect("writing");
}

/// The first `fraction` of a copy of `src`.
pub(crate) fn truncated(src: &Path, dst: &Path, fraction: f64) {
    let b = std::fs::read(src).expect("reading");
    std::fs::write(dst, &b[..(b.len() as f64 * fraction) as usize]).expect("writing");
}

pub(crate) use vfaug_tests::copy_dir;

/// Valid inputs made once per test binary: a tiny dataset, a demo file and an MLP checkpoint
/// (each checked to be accepted, so a test's failure is its corruption's doing). Tests copy them
/// before damaging them.
#[derive(Debug)]
pub(crate) struct Fixtures {
    pub(crate) dataset: PathBuf,
    pub(crate) demos: PathBuf,
    pub(crate) model: PathBuf,
}

pub(crate) fn fixtures() -> &'static Fixtures {
    static F: OnceLock<Fixtures> = OnceLock::new();
    F.get_or_init(|| {
        // Statics are never dropped, so the directory carries the pid and those of dead test
        // processes are removed here.
        let base = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/test-tmp");
        if let Ok(rd) = std::fs::read_dir(&base) {
            for e in rd.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if let Some(pid) = name.strip_prefix("bad-input-fixtures-")
                    && !Path::new(&format!("/proc/{pid}")).exists()
                {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let dir = base.join(format!("bad-input-fixtures-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("fixture dir");
        let cfg = dir.join("tiny.toml");
        std::fs::write(&cfg, TINY).expect("config");
        let g = dir.join("g");
        let o = run(&[
            "generate",
            "--config",
            s(&cfg),
            "--out",
            s(&g),
            "--in-process",
            "-q",
        ]);
        assert!(o.status.success(), "fixture generate: {}", stderr(&o));
        let demos = dir.join("demos.vfe");
        let o = run(&[
            "demos",
            "--config",
            s(&cfg),
            "--count",
            "2",
            "--out",
            s(&demos),
            "--in-process",
            "-q",
        ]);
        assert!(o.status.success(), "fixture demos: {}", stderr(&o));
        let dataset = g.join("dataset.mcap");
        let model = dir.join("model");
        let o = run(&[
            "train",
            "--dataset",
            s(&dataset),
            "--policy",
            "mlp",
            "--epochs",
            "1",
            "--out",
            s(&model),
            "-q",
        ]);
        assert!(o.status.success(), "fixture train: {}", stderr(&o));
        for f in [&dataset, &demos] {
            let o = run(&["inspect", s(f)]);
            assert!(
                o.status.success(),
                "inspect {}: {}",
                f.display(),
                stderr(&o)
            );
        }
        let o = run(&[
            "eval",
            "--model",
            s(&model),
            "--episodes",
            "1",
            "--perturb-steps",
            "0",
            "--in-process",
            "-q",
        ]);
        assert!(o.status.success(), "fixture eval: {}", stderr(&o));
        Fixtures {
            dataset,
            demos,
            model,
        }
    })
}

pub(crate) fn whoami_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("Uid:"))
                .and_then(|v| v.split_whitespace().next().map(|u| u == "0"))
        })
        .unwrap_or(false)
}

/// A tmpfs mounted for a test, unmounted on drop (declare it after the `TempDir` it lives in,
/// so it is dropped first).
#[derive(Debug)]
pub(crate) struct Mount(pub(crate) PathBuf);

impl Mount {
    /// Mounts a tmpfs with `opts` at `dir`; `None` where mounting is not permitted.
    pub(crate) fn tmpfs(dir: &Path, opts: &str) -> Option<Self> {
        std::fs::create_dir_all(dir).expect("mount point");
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", opts, "tmpfs", s(dir)])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|st| st.success());
        ok.then(|| Self(dir.to_path_buf()))
    }

    pub(crate) fn remount(&self, opts: &str) {
        let st = Command::new("mount")
            .args(["-o", opts, s(&self.0)])
            .status()
            .expect("mount runs");
        assert!(st.success(), "remount {opts} failed");
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let umount = |extra: &[&str]| {
            Command::new("umount")
                .args(extra)
                .arg(&self.0)
                .status()
                .is_ok_and(|st| st.success())
        };
        if !umount(&[]) {
            let _ = umount(&["-l"]);
        }
    }
}

/// Restores a directory's permissions on drop (the `chmod 0555` fallback).
#[derive(Debug)]
pub(crate) struct Chmod(pub(crate) PathBuf);

impl Drop for Chmod {
    fn drop(&mut self) {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&self.0, std::fs::Permissions::from_mode(0o755));
    }
}

/// `vfaug generate --config FILE` into `dir/out`, in-process.
pub(crate) fn generate_with(dir: &TempDir, cfg: &Path) -> Output {
    run(&[
        "generate",
        "--config",
        s(cfg),
        "--out",
        s(&dir.join("out")),
        "--in-process",
        "-q",
    ])
}

/// A configuration case: `generate` is refused with exit code 2 and `words` in the message, and
/// writes nothing (not even its output directory).
pub(crate) fn config_case(name: &str, text: &str, words: &[&str]) -> String {
    let dir = TempDir::new(name);
    let cfg = config(&dir, "bad.toml", text);
    let before = tree(&dir.0);
    let err = fails(&generate_with(&dir, &cfg), 2, words);
    unchanged(&dir.0, &before);
    err
}
