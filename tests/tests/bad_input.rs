//! The bad-input catalogue: one test per way of handing `vfaug` something wrong. Each asserts
//! (a) a non-zero exit, (b) an error on stderr naming the problem — the field, file or flag and
//! what was expected (the key words of the message) — and no panic, and (c) that nothing already
//! written is lost or clobbered: the test directory holds the same files with the same bytes
//! afterwards, and no half-written output or temporary remains. `docs/errors.md` lists every case
//! with the message users see.
//!
//! The stale-worker case (a worker of an earlier run still alive) is
//! `pool::concurrent_runs_and_leftover_workers_do_not_interfere`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};
use vfaug_tests::{TempDir, bin, stderr};

/// The smallest datasets: 2 demonstrations, 2 rollouts.
const TINY: &str = "[dataset]\ndemos = 2\nrollouts = 2\nrnd_demos = 2\n";

/// A run that takes longer than this is killed and fails the test (a hang is a bug too).
const TIMEOUT: Duration = Duration::from_secs(300);

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Runs `vfaug` with `args` and the extra environment `env`; returns its output and pid.
fn run_env(args: &[&str], env: &[(&str, &str)]) -> (Output, u32) {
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

fn run(args: &[&str]) -> Output {
    run_env(args, &[]).0
}

/// Asserts a clean failure: exit code `code` (2 for configuration errors, 1 otherwise), no
/// panic, and every one of `words` in stderr. Returns stderr.
fn fails(out: &Output, code: i32, words: &[&str]) -> String {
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
fn tree(dir: &Path) -> BTreeMap<String, Option<Vec<u8>>> {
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
fn unchanged(dir: &Path, before: &BTreeMap<String, Option<Vec<u8>>>) {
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
fn config(dir: &TempDir, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("writing a config");
    p
}

/// Flips one bit of the byte at `at` (a fraction of the length) of a copy of `src`.
fn flipped(src: &Path, dst: &Path, at: f64) {
    let n = std::fs::metadata(src).expect("stat").len() as usize;
    flipped_at(src, dst, ((n as f64 * at) as usize).min(n - 1));
}

/// Flips one bit of byte `i` of a copy of `src`.
fn flipped_at(src: &Path, dst: &Path, i: usize) {
    let mut b = std::fs::read(src).expect("reading");
    b[i] ^= 0x01;
    std::fs::write(dst, b).expect("writing");
}

/// The first `fraction` of a copy of `src`.
fn truncated(src: &Path, dst: &Path, fraction: f64) {
    let b = std::fs::read(src).expect("reading");
    std::fs::write(dst, &b[..(b.len() as f64 * fraction) as usize]).expect("writing");
}

fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).expect("mkdir");
    for e in std::fs::read_dir(src).expect("ls").flatten() {
        std::fs::copy(e.path(), dst.join(e.file_name())).expect("copy");
    }
}

/// Valid inputs made once per test binary: a tiny dataset, a demo file and an MLP checkpoint
/// (each checked to be accepted, so a test's failure is its corruption's doing). Tests copy them
/// before damaging them.
#[derive(Debug)]
struct Fixtures {
    dataset: PathBuf,
    demos: PathBuf,
    model: PathBuf,
}

fn fixtures() -> &'static Fixtures {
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

fn whoami_root() -> bool {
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
struct Mount(PathBuf);

impl Mount {
    /// Mounts a tmpfs with `opts` at `dir`; `None` where mounting is not permitted.
    fn tmpfs(dir: &Path, opts: &str) -> Option<Self> {
        std::fs::create_dir_all(dir).expect("mount point");
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", opts, "tmpfs", s(dir)])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|st| st.success());
        ok.then(|| Self(dir.to_path_buf()))
    }

    fn remount(&self, opts: &str) {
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
struct Chmod(PathBuf);

impl Drop for Chmod {
    fn drop(&mut self) {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&self.0, std::fs::Permissions::from_mode(0o755));
    }
}

/// `vfaug generate --config FILE` into `dir/out`, in-process.
fn generate_with(dir: &TempDir, cfg: &Path) -> Output {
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
fn config_case(name: &str, text: &str, words: &[&str]) -> String {
    let dir = TempDir::new(name);
    let cfg = config(&dir, "bad.toml", text);
    let before = tree(&dir.0);
    let err = fails(&generate_with(&dir, &cfg), 2, words);
    unchanged(&dir.0, &before);
    err
}

// ---------------------------------------------------------------------------------------------
// Configuration files

#[test]
fn config_malformed_toml() {
    let err = config_case(
        "bi-cfg-syntax",
        "[dataset\ndemos = 2\n",
        &["invalid config", "bad.toml", "TOML parse error", "line 1"],
    );
    assert!(err.contains("[dataset"), "shows the line: {err}");
}

#[test]
fn config_wrong_type() {
    config_case(
        "bi-cfg-type",
        "[dataset]\ndemos = \"two\"\n",
        &["invalid config", "bad.toml", "demos", "invalid type", "u64"],
    );
}

#[test]
fn config_out_of_range_value() {
    config_case(
        "bi-cfg-range",
        "[field]\nuniform_share = 1.5\n",
        &[
            "invalid config value",
            "`field.uniform_share` = 1.5",
            "expected a finite number in [0, 1]",
        ],
    );
}

#[test]
fn config_nan_value() {
    config_case(
        "bi-cfg-nan",
        "[task.cube]\nmass = nan\n",
        &[
            "`task.cube.mass` = NaN",
            "expected a finite number in (0, 100]",
        ],
    );
}

#[test]
fn config_inf_value() {
    config_case(
        "bi-cfg-inf",
        "[field]\nalpha = inf\n",
        &[
            "`field.alpha` = inf",
            "expected a finite number in (0, 1000]",
        ],
    );
}

#[test]
fn config_unknown_field() {
    config_case(
        "bi-cfg-unknown",
        "[dataset]\ndemoss = 2\n",
        &[
            "bad.toml",
            "unknown field `demoss`",
            "expected one of",
            "`demos`",
        ],
    );
}

#[test]
fn config_file_missing() {
    let dir = TempDir::new("bi-cfg-missing");
    let cfg = dir.join("nonexistent.toml");
    let before = tree(&dir.0);
    fails(
        &generate_with(&dir, &cfg),
        2,
        &[
            "cannot read config file",
            s(&cfg),
            "No such file or directory",
        ],
    );
    unchanged(&dir.0, &before);
}

// ---------------------------------------------------------------------------------------------
// Demo files (`.vfe`, from `vfaug demos`): read by `augment`, `train` and `inspect`

/// Runs the demo-file consumers on `file`, each with `--force` onto an output that already
/// exists; each fails with `words` and nothing in the directory changes.
fn demo_file_consumers(dir: &TempDir, file: &Path, words: &[&str]) {
    let f = s(file);
    let old_aug = dir.join("aug.mcap");
    std::fs::write(&old_aug, b"an earlier augment output").expect("w");
    let old_model = dir.join("model");
    std::fs::create_dir_all(&old_model).expect("mkdir");
    std::fs::write(old_model.join("policy.json"), b"{\"earlier\": true}").expect("w");
    let before = tree(&dir.0);
    let runs = [
        vec![
            "augment",
            "--demos",
            f,
            "--total",
            "2",
            "--out",
            s(&old_aug),
            "--force",
            "--in-process",
            "-q",
        ],
        vec![
            "train",
            "--dataset",
            f,
            "--epochs",
            "1",
            "--out",
            s(&old_model),
            "--force",
            "-q",
        ],
        vec!["inspect", f],
    ];
    for args in &runs {
        fails(&run(args), 1, words);
        unchanged(&dir.0, &before);
    }
}

#[test]
fn demo_file_missing() {
    let dir = TempDir::new("bi-demo-missing");
    let f = dir.join("none.vfe");
    demo_file_consumers(&dir, &f, &[s(&f), "No such file or directory"]);
}

#[test]
fn demo_file_truncated() {
    let dir = TempDir::new("bi-demo-trunc");
    let f = dir.join("short.vfe");
    truncated(&fixtures().demos, &f, 0.5);
    demo_file_consumers(
        &dir,
        &f,
        &[
            s(&f),
            "not a valid vfaug episode file",
            "checksum mismatch",
            "truncated or corrupted",
        ],
    );
}

#[test]
fn demo_file_corrupted() {
    let dir = TempDir::new("bi-demo-flip");
    let f = dir.join("flipped.vfe");
    flipped(&fixtures().demos, &f, 0.5);
    demo_file_consumers(
        &dir,
        &f,
        &[
            s(&f),
            "not a valid vfaug episode file",
            "checksum mismatch",
            "truncated or corrupted",
        ],
    );
}

// ---------------------------------------------------------------------------------------------
// Datasets (`.mcap`, from `vfaug generate`): read by `inspect`, `train` and `export`

/// Runs the dataset consumers on `file`, `train` and `export` with `--force` onto outputs that
/// already exist; each fails naming the file (plus `words`) and nothing in the directory changes.
fn dataset_consumers(dir: &TempDir, file: &Path, words: &[&str]) {
    let f = s(file);
    let old_model = dir.join("model");
    std::fs::create_dir_all(&old_model).expect("mkdir");
    std::fs::write(old_model.join("policy.json"), b"{\"earlier\": true}").expect("w");
    let old_export = dir.join("zarr");
    std::fs::create_dir_all(&old_export).expect("mkdir");
    std::fs::write(old_export.join(".zgroup"), b"{\"zarr_format\": 2}").expect("w");
    let before = tree(&dir.0);
    let runs = [
        vec!["inspect", f],
        vec![
            "train",
            "--dataset",
            f,
            "--epochs",
            "1",
            "--out",
            s(&old_model),
            "--force",
            "-q",
        ],
        vec![
            "export",
            "--dataset",
            f,
            "--format",
            "zarr",
            "--out",
            s(&old_export),
            "--force",
        ],
    ];
    for args in &runs {
        let err = fails(&run(args), 1, words);
        assert!(err.contains(f), "names the file: {err}");
        unchanged(&dir.0, &before);
    }
}

#[test]
fn dataset_missing() {
    let dir = TempDir::new("bi-data-missing");
    let f = dir.join("none.mcap");
    dataset_consumers(&dir, &f, &["No such file or directory"]);
}

#[test]
fn dataset_truncated() {
    let dir = TempDir::new("bi-data-trunc");
    let f = dir.join("short.mcap");
    truncated(&fixtures().dataset, &f, 0.5);
    dataset_consumers(
        &dir,
        &f,
        &[
            "is not a valid vfaug dataset",
            "does not end with the MCAP footer and magic",
            "truncated",
        ],
    );
}

/// A flipped bit in the data section (the middle of the file: a compressed chunk) and one in
/// the summary section (300 bytes before the end: the statistics and indexes that indexed
/// readers seek with), each caught by that section's CRC before anything is decoded.
#[test]
fn dataset_corrupted() {
    let dir = TempDir::new("bi-data-flip");
    let src = &fixtures().dataset;
    let f = dir.join("flipped.mcap");
    flipped(src, &f, 0.5);
    dataset_consumers(
        &dir,
        &f,
        &[
            "is not a valid vfaug dataset",
            "data section CRC failed",
            "the file is corrupted",
        ],
    );
    let dir = TempDir::new("bi-data-flip-summary");
    let f = dir.join("flipped.mcap");
    let n = std::fs::metadata(src).expect("stat").len() as usize;
    flipped_at(src, &f, n - 300);
    dataset_consumers(
        &dir,
        &f,
        &[
            "is not a valid vfaug dataset",
            "summary section CRC failed",
            "the file is corrupted",
        ],
    );
}

// ---------------------------------------------------------------------------------------------
// Policy checkpoints (a directory from `vfaug train`): read by `vfaug eval --model DIR`

fn eval_fails(model: &Path, words: &[&str]) {
    let dir = model.parent().expect("parent");
    let before = tree(dir);
    let o = run(&[
        "eval",
        "--model",
        s(model),
        "--episodes",
        "1",
        "--perturb-steps",
        "0",
        "--in-process",
        "-q",
    ]);
    let err = fails(&o, 1, words);
    // An existing directory is named by its canonical path.
    let canonical = std::fs::canonicalize(model).unwrap_or_else(|_| model.to_path_buf());
    assert!(
        err.contains(s(model)) || err.contains(s(&canonical)),
        "names the checkpoint: {err}"
    );
    unchanged(dir, &before);
}

#[test]
fn checkpoint_directory_missing() {
    let dir = TempDir::new("bi-ckpt-missing");
    eval_fails(
        &dir.join("no-model"),
        &["--model", "no such checkpoint directory"],
    );
}

#[test]
fn checkpoint_weights_missing() {
    let dir = TempDir::new("bi-ckpt-noweights");
    let m = dir.join("model");
    copy_dir(&fixtures().model, &m);
    std::fs::remove_file(m.join("model.safetensors")).expect("rm");
    eval_fails(&m, &["invalid checkpoint", "model.safetensors is missing"]);
}

#[test]
fn checkpoint_weights_truncated() {
    let dir = TempDir::new("bi-ckpt-trunc");
    let m = dir.join("model");
    copy_dir(&fixtures().model, &m);
    let w = m.join("model.safetensors");
    let bytes = std::fs::read(&w).expect("read");
    std::fs::write(&w, &bytes[..bytes.len() / 2]).expect("write");
    eval_fails(
        &m,
        &[
            "invalid checkpoint",
            "model.safetensors is not a readable safetensors file",
            "truncated or corrupted",
        ],
    );
}

#[test]
fn checkpoint_sidecar_corrupted() {
    let dir = TempDir::new("bi-ckpt-json");
    let m = dir.join("model");
    copy_dir(&fixtures().model, &m);
    // `{` becomes `z`: the sidecar is no longer JSON.
    flipped(
        &fixtures().model.join("policy.json"),
        &m.join("policy.json"),
        0.0,
    );
    eval_fails(
        &m,
        &["invalid checkpoint", "policy.json", "line 1 column 1"],
    );
}

// ---------------------------------------------------------------------------------------------
// Outputs that exist: refused unless --force

/// Asserts the run is refused because `existing` exists, and nothing under `dir` changed.
fn refused(dir: &TempDir, args: &[&str], existing: &Path) {
    let before = tree(&dir.0);
    fails(
        &run(args),
        1,
        &[s(existing), "already exists", "pass --force to replace it"],
    );
    unchanged(&dir.0, &before);
}

#[test]
fn output_exists_generate() {
    let dir = TempDir::new("bi-out-generate");
    let cfg = config(&dir, "c.toml", TINY);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(out.join("dataset.mcap"), b"an earlier dataset").expect("w");
    let args = [
        "generate",
        "--config",
        s(&cfg),
        "--out",
        s(&out),
        "--in-process",
        "-q",
    ];
    refused(&dir, &args, &out.join("dataset.mcap"));
}

#[test]
fn output_exists_generate_summary_only() {
    let dir = TempDir::new("bi-out-summary");
    let cfg = config(&dir, "c.toml", TINY);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(out.join("summary.json"), b"{\"earlier\": true}").expect("w");
    let args = [
        "generate",
        "--config",
        s(&cfg),
        "--out",
        s(&out),
        "--in-process",
        "-q",
    ];
    refused(&dir, &args, &out.join("summary.json"));
}

#[test]
fn output_exists_train() {
    let dir = TempDir::new("bi-out-train");
    let m = dir.join("model");
    copy_dir(&fixtures().model, &m);
    let args = [
        "train",
        "--dataset",
        s(&fixtures().dataset),
        "--epochs",
        "1",
        "--out",
        s(&m),
        "-q",
    ];
    refused(&dir, &args, &m.join("policy.json"));
}

#[test]
fn output_exists_demos() {
    let dir = TempDir::new("bi-out-demos");
    let f = dir.join("demos.vfe");
    std::fs::write(&f, b"an earlier demo file").expect("w");
    let args = [
        "demos",
        "--count",
        "1",
        "--out",
        s(&f),
        "--in-process",
        "-q",
    ];
    refused(&dir, &args, &f);
}

#[test]
fn output_exists_augment() {
    let dir = TempDir::new("bi-out-augment");
    let f = dir.join("aug.mcap");
    std::fs::write(&f, b"an earlier augment output").expect("w");
    let args = [
        "augment",
        "--demos",
        s(&fixtures().demos),
        "--total",
        "2",
        "--out",
        s(&f),
        "--in-process",
        "-q",
    ];
    refused(&dir, &args, &f);
}

#[test]
fn output_exists_export() {
    let dir = TempDir::new("bi-out-export");
    let out = dir.join("zarr");
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(out.join(".zgroup"), b"{\"zarr_format\": 2}").expect("w");
    let args = [
        "export",
        "--dataset",
        s(&fixtures().dataset),
        "--format",
        "zarr",
        "--out",
        s(&out),
    ];
    refused(&dir, &args, &out);
}

/// `vfaug plot trajectories --out FILE` refuses an existing figure unless `--force`.
#[test]
fn output_exists_plot() {
    let dir = TempDir::new("bi-out-plot");
    let f = dir.join("fig1.png");
    std::fs::write(&f, b"an earlier figure").expect("w");
    let args = [
        "plot",
        "trajectories",
        "--dataset",
        s(&fixtures().dataset),
        "--out",
        s(&f),
    ];
    refused(&dir, &args, &f);
}

// ---------------------------------------------------------------------------------------------
// Unwritable and full output directories

/// An unwritable output directory. Root ignores permissions, so the directory is a read-only
/// tmpfs (mounted read-write to put a file in it, then remounted read-only); where mounting is
/// not permitted (not root) it is `chmod 0555` instead. Every writer fails before doing any
/// work, naming the directory, and the file in it is untouched.
#[test]
fn unwritable_output_directory() {
    let dir = TempDir::new("bi-readonly");
    let ro = dir.join("ro");
    let mount = Mount::tmpfs(&ro, "size=1m");
    std::fs::write(ro.join("keep.txt"), b"written before").expect("w");
    let _chmod;
    let reason = match &mount {
        Some(m) => {
            m.remount("remount,ro");
            "Read-only file system"
        }
        None => {
            if whoami_root() {
                eprintln!("skipped: root without permission to mount; chmod would not stop root");
                return;
            }
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).expect("chmod");
            _chmod = Chmod(ro.clone());
            "Permission denied"
        }
    };
    let cfg = config(&dir, "c.toml", TINY);
    let before = tree(&dir.0);
    let sub = ro.join("out");
    let (demos, model, zarr) = (ro.join("demos.vfe"), ro.join("model"), ro.join("zarr"));
    let cases: Vec<(Vec<&str>, Vec<String>)> = vec![
        // The directory exists but cannot take a file.
        (
            vec![
                "generate",
                "--config",
                s(&cfg),
                "--out",
                s(&ro),
                "--in-process",
                "-q",
            ],
            vec![format!("cannot write to the output directory {}", s(&ro))],
        ),
        // The directory would have to be created inside it.
        (
            vec![
                "generate",
                "--config",
                s(&cfg),
                "--out",
                s(&sub),
                "--in-process",
                "-q",
            ],
            vec![format!("cannot create directory {}", s(&sub))],
        ),
        (
            vec![
                "demos",
                "--count",
                "1",
                "--out",
                s(&demos),
                "--in-process",
                "-q",
            ],
            vec![format!("cannot write to the output directory {}", s(&ro))],
        ),
        (
            vec![
                "train",
                "--dataset",
                s(&fixtures().dataset),
                "--epochs",
                "1",
                "--out",
                s(&model),
                "-q",
            ],
            vec![format!("cannot create directory {}", s(&model))],
        ),
        (
            vec![
                "export",
                "--dataset",
                s(&fixtures().dataset),
                "--format",
                "zarr",
                "--out",
                s(&zarr),
            ],
            vec![s(&ro).to_string()],
        ),
    ];
    for (args, words) in &cases {
        let mut w: Vec<&str> = words.iter().map(String::as_str).collect();
        w.push(reason);
        fails(&run(args), 1, &w);
        unchanged(&dir.0, &before);
    }
    drop(mount);
}

/// A full disk: `generate --force` into a 256 KiB tmpfs that already holds a `dataset.mcap`,
/// with a configuration whose dataset is larger than that. The error says there is no space;
/// the partial temporary is removed and the earlier dataset is intact. Where mounting is not
/// permitted (not root), the same limit comes from `RLIMIT_FSIZE` instead (`sh -c 'trap ""
/// XFSZ; ulimit -f 64; exec ...'`), and the error is the EFBIG "File too large".
#[test]
fn full_disk_during_generate() {
    let dir = TempDir::new("bi-full");
    // 2 demonstrations and up to 60 rollouts with the scene: well over 256 KiB; the write fails
    // while the rollouts stream in.
    let cfg = config(
        &dir,
        "c.toml",
        "[dataset]\ndemos = 2\nrollouts = 60\nrnd_demos = 2\n",
    );
    let full = dir.join("full");
    let mount = Mount::tmpfs(&full, "size=256k");
    let out = full.join("out");
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(
        out.join("dataset.mcap"),
        b"an earlier dataset, to survive a failed --force run\n".repeat(32),
    )
    .expect("w");
    let before = tree(&dir.0);
    let args = [
        "generate",
        "--config",
        s(&cfg),
        "--out",
        s(&out),
        "--force",
        "--in-process",
        "-q",
    ];
    let (o, reason) = run_on_full_disk(mount.is_some(), &args);
    fails(
        &o,
        1,
        &["writing the dataset", s(&out.join("dataset.mcap")), reason],
    );
    unchanged(&dir.0, &before);
    drop(mount);
}

/// Runs `vfaug args` where the disk is full: on the small tmpfs if `mounted`, else under a
/// 64-block `RLIMIT_FSIZE`. Returns the output and the error text expected from the OS.
fn run_on_full_disk(mounted: bool, args: &[&str]) -> (Output, &'static str) {
    if mounted {
        return (run(args), "No space left on device");
    }
    let o = Command::new("sh")
        .arg("-c")
        .arg("trap '' XFSZ; ulimit -f 64; exec \"$0\" \"$@\"")
        .arg(bin("vfaug"))
        .args(args)
        .output()
        .expect("sh runs");
    (o, "File too large")
}

/// A full disk when a checkpoint is saved: `train --force` into a 256 KiB tmpfs (the MLP's
/// weights are about 540 KB) that holds an earlier checkpoint's `policy.json`. The error names
/// the weights file and says there is no space; no temporary remains and the earlier sidecar is
/// intact. Without permission to mount, `RLIMIT_FSIZE` as in [`full_disk_during_generate`].
#[test]
fn full_disk_during_train() {
    let dir = TempDir::new("bi-full-train");
    let full = dir.join("full");
    let mount = Mount::tmpfs(&full, "size=256k");
    let model = full.join("model");
    std::fs::create_dir_all(&model).expect("mkdir");
    std::fs::write(model.join("policy.json"), b"{\"earlier\": true}").expect("w");
    let before = tree(&dir.0);
    let args = [
        "train",
        "--dataset",
        s(&fixtures().dataset),
        "--epochs",
        "1",
        "--out",
        s(&model),
        "--force",
        "-q",
    ];
    let (o, reason) = run_on_full_disk(mount.is_some(), &args);
    fails(&o, 1, &[s(&model.join("model.safetensors")), reason]);
    unchanged(&dir.0, &before);
    drop(mount);
}

// ---------------------------------------------------------------------------------------------
// Worker binaries

#[test]
fn worker_binary_missing() {
    let dir = TempDir::new("bi-noworker");
    let cfg = config(&dir, "c.toml", TINY);
    let out = dir.join("out");
    let (o, _) = run_env(
        &[
            "generate",
            "--config",
            s(&cfg),
            "--out",
            s(&out),
            "--workers",
            "1",
            "-q",
        ],
        &[("VFAUG_WORKER", "/nonexistent")],
    );
    fails(&o, 1, &["/nonexistent", "VFAUG_WORKER", "missing"]);
    assert!(tree(&out).is_empty(), "nothing written: {:?}", tree(&out));
}

/// The worker of another build: `VFAUG_TEST_WIRE_VERSION=99` makes `vfaug-worker` announce wire
/// version 99 in its READY message; the coordinator refuses it at the handshake and its worker
/// does not outlive it.
#[test]
fn worker_binary_of_another_wire_version() {
    let dir = TempDir::new("bi-wire");
    let cfg = config(&dir, "c.toml", TINY);
    let out = dir.join("out");
    let t0 = Instant::now();
    let (o, pid) = run_env(
        &[
            "generate",
            "--config",
            s(&cfg),
            "--out",
            s(&out),
            "--workers",
            "1",
            "-q",
        ],
        &[("VFAUG_TEST_WIRE_VERSION", "99")],
    );
    fails(
        &o,
        1,
        &["the worker binary speaks wire version 99", "rebuild both"],
    );
    assert!(tree(&out).is_empty(), "nothing written: {:?}", tree(&out));
    assert!(t0.elapsed() < Duration::from_secs(60), "refused promptly");
    // Its worker (`--parent <pid>`) exits too.
    let parent = pid.to_string();
    let t1 = Instant::now();
    let workers_of = || -> Vec<u32> {
        let Ok(rd) = std::fs::read_dir("/proc") else {
            return Vec::new();
        };
        rd.flatten()
            .filter_map(|e| e.file_name().to_string_lossy().parse::<u32>().ok())
            .filter(|p| {
                let cmd = std::fs::read(format!("/proc/{p}/cmdline")).unwrap_or_default();
                let args: Vec<&[u8]> = cmd.split(|b| *b == 0).collect();
                args.first().is_some_and(|a| a.ends_with(b"vfaug-worker"))
                    && args
                        .windows(2)
                        .any(|w| w[0] == b"--parent" && w[1] == parent.as_bytes())
                    && vfaug_tests::alive(*p)
            })
            .collect()
    };
    while !workers_of().is_empty() && t1.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(workers_of().is_empty(), "workers left: {:?}", workers_of());
}

// ---------------------------------------------------------------------------------------------
// Command-line values

#[test]
fn flag_workers_zero() {
    let dir = TempDir::new("bi-flag-workers");
    let cfg = config(&dir, "c.toml", TINY);
    let out = dir.join("out");
    let o = run(&[
        "generate",
        "--config",
        s(&cfg),
        "--out",
        s(&out),
        "--workers",
        "0",
        "-q",
    ]);
    fails(&o, 1, &["--workers must be at least 1"]);
    assert!(tree(&out).is_empty(), "nothing written: {:?}", tree(&out));
}

#[test]
fn flag_eval_episodes_zero() {
    let o = run(&[
        "eval",
        "--model",
        "scripted",
        "--episodes",
        "0",
        "--in-process",
        "-q",
    ]);
    fails(&o, 1, &["--episodes must be at least 1"]);
}

#[test]
fn flag_eval_perturb_step_past_horizon() {
    let o = run(&[
        "eval",
        "--model",
        "scripted",
        "--episodes",
        "1",
        "--perturb-steps",
        "0,500",
        "--in-process",
        "-q",
    ]);
    fails(
        &o,
        1,
        &["--perturb-steps 500", "must be below the horizon (200)"],
    );
}

#[test]
fn flag_shard_index_not_below_shard_count() {
    let dir = TempDir::new("bi-flag-shard");
    let cfg = config(&dir, "c.toml", TINY);
    let out = dir.join("out");
    let o = run(&[
        "generate",
        "--config",
        s(&cfg),
        "--out",
        s(&out),
        "--shard-index",
        "2",
        "--shard-count",
        "2",
        "--in-process",
        "-q",
    ]);
    fails(
        &o,
        1,
        &[
            "shard index 2 is out of range for 2 shards",
            "--shard-index/--shard-count",
            "indices are 0..1",
        ],
    );
    assert!(!out.exists(), "nothing written");
}

#[test]
fn flag_shard_count_zero() {
    let dir = TempDir::new("bi-flag-shard0");
    let out = dir.join("out");
    let o = run(&[
        "generate",
        "--out",
        s(&out),
        "--shard-index",
        "0",
        "--shard-count",
        "0",
        "--in-process",
        "-q",
    ]);
    fails(&o, 1, &["the shard count must be at least 1"]);
    assert!(!out.exists(), "nothing written");
}

#[test]
fn flag_train_epochs_zero() {
    let dir = TempDir::new("bi-flag-epochs");
    let out = dir.join("model");
    let o = run(&[
        "train",
        "--dataset",
        s(&fixtures().dataset),
        "--epochs",
        "0",
        "--out",
        s(&out),
        "-q",
    ]);
    fails(&o, 1, &["--epochs must be at least 1"]);
    assert!(!out.exists(), "nothing written");
}

#[test]
fn flag_demos_count_zero() {
    let dir = TempDir::new("bi-flag-count");
    let out = dir.join("demos.vfe");
    let o = run(&[
        "demos",
        "--count",
        "0",
        "--out",
        s(&out),
        "--in-process",
        "-q",
    ]);
    fails(&o, 1, &["--count must be at least 1"]);
    assert!(!out.exists(), "nothing written");
}

#[test]
fn flag_augment_needs_one_target() {
    let dir = TempDir::new("bi-flag-target");
    let out = dir.join("aug.mcap");
    let o = run(&[
        "augment",
        "--demos",
        s(&fixtures().demos),
        "--out",
        s(&out),
        "--in-process",
        "-q",
    ]);
    fails(&o, 1, &["give exactly one of --per-demo K or --total M"]);
    assert!(!out.exists(), "nothing written");
}
