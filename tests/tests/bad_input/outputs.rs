//! Outputs: existing outputs are not clobbered; unwritable and full output directories.

use crate::common::*;
use std::path::Path;
use std::process::{Command, Output};
use vfaug_tests::{TempDir, bin};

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

/// A disk that cannot hold the dataset: `generate --force` into a 256 KiB tmpfs (the dataset's
/// upper estimate is 4.7 MiB) is refused before any work, naming the free space and the estimate;
/// the earlier dataset is intact. Skipped where mounting is not permitted.
#[test]
fn full_disk_before_generate() {
    let dir = TempDir::new("bi-full-before");
    let cfg = config(
        &dir,
        "c.toml",
        "[dataset]\ndemos = 2\nrollouts = 60\nrnd_demos = 2\n",
    );
    let full = dir.join("full");
    let Some(mount) = Mount::tmpfs(&full, "size=256k") else {
        eprintln!("skipped: mounting a tmpfs is not permitted here");
        return;
    };
    let out = full.join("out");
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(out.join("dataset.mcap"), b"an earlier dataset\n").expect("w");
    let before = tree(&dir.0);
    let t0 = std::time::Instant::now();
    let o = run(&force_generate(&cfg, &out));
    fails(
        &o,
        1,
        &[
            "disk space: ",
            s(&out),
            "KiB free, the dataset needs up to 4.7 MiB",
        ],
    );
    // Refused up front: no demonstration was planned (they take seconds).
    assert!(t0.elapsed().as_secs() < 5, "{:?}", t0.elapsed());
    unchanged(&dir.0, &before);
    drop(mount);
}

/// A disk that fills while the dataset is written: `generate --force` into an 8 MiB tmpfs (room
/// for the dataset's upper estimate, so the run starts) that another writer fills once the
/// dataset's temporary exists. The error names the dataset and says there is no space; the
/// partial temporary is removed and the earlier dataset is intact. Where mounting is not
/// permitted (not root), the limit comes from `RLIMIT_FSIZE` instead (`sh -c 'trap "" XFSZ;
/// ulimit -f 64; exec ...'`), and the error is the EFBIG "File too large".
#[test]
fn full_disk_during_generate() {
    fill_the_disk_during_generate("bi-full", &["--in-process"]);
}

/// [`full_disk_during_generate`] on a pool, whose dataset is written on the coordinator's writer
/// thread: the error that thread meets is the run's, reported the same way, and the temporary
/// goes too.
#[test]
fn full_disk_on_the_pools_writer_thread() {
    fill_the_disk_during_generate("bi-full-pool", &["--workers", "2"]);
}

/// The body of the full-disk tests: `generate --force` on the executor `exec` names.
fn fill_the_disk_during_generate(name: &str, exec: &[&str]) {
    let dir = TempDir::new(name);
    // 2 demonstrations and up to 60 rollouts with the scene: seconds of rollouts streaming in
    // after the writer has started.
    let cfg = config(
        &dir,
        "c.toml",
        "[dataset]\ndemos = 2\nrollouts = 60\nrnd_demos = 2\n",
    );
    let full = dir.join("full");
    let mount = Mount::tmpfs(&full, "size=8m");
    let out = full.join("out");
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(
        out.join("dataset.mcap"),
        b"an earlier dataset, to survive a failed --force run\n".repeat(32),
    )
    .expect("w");
    let before = tree(&dir.0);
    let args = force_generate_on(&cfg, &out, exec);
    let (o, reason) = if mount.is_some() {
        let child = Command::new(bin("vfaug"))
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("spawn");
        let temp = out.join(format!(".dataset.mcap.{}.tmp", child.id()));
        let t0 = std::time::Instant::now();
        while !temp.exists() && t0.elapsed().as_secs() < 60 {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        // Another writer takes what is left (ENOSPC ends it: the disk is full).
        let filler = full.join("filler");
        let mut f = std::fs::File::create(&filler).expect("filler");
        let block = vec![0u8; 64 << 10];
        while std::io::Write::write_all(&mut f, &block).is_ok() {}
        let o = child.wait_with_output().expect("wait");
        drop(f);
        std::fs::remove_file(&filler).expect("rm filler");
        (o, "No space left on device")
    } else {
        run_on_full_disk(false, &args)
    };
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
    (run_with_file_limit(64, args), "File too large")
}

/// `generate --force` of `cfg` into `out`, in-process and quiet: the run the full-disk tests
/// start over an earlier dataset.
fn force_generate<'a>(cfg: &'a std::path::Path, out: &'a std::path::Path) -> Vec<&'a str> {
    force_generate_on(cfg, out, &["--in-process"])
}

/// [`force_generate`] on the executor the flags `exec` name.
fn force_generate_on<'a>(
    cfg: &'a std::path::Path,
    out: &'a std::path::Path,
    exec: &[&'a str],
) -> Vec<&'a str> {
    let mut args = vec![
        "generate",
        "--config",
        s(cfg),
        "--out",
        s(out),
        "--force",
        "-q",
    ];
    args.extend_from_slice(exec);
    args
}

/// `vfaug args` with files limited to `blocks` × 512 bytes (`RLIMIT_FSIZE`; a write past it
/// fails with EFBIG, the signal ignored).
fn run_with_file_limit(blocks: u32, args: &[&str]) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f {blocks}; exec \"$0\" \"$@\""
        ))
        .arg(bin("vfaug"))
        .args(args)
        .output()
        .expect("sh runs")
}

/// Regression: a disk full at the dataset's very first bytes crashed `generate` (exit 101, a
/// panic in mcap's `Drop`, "self.writer should never be None") instead of naming the file. CI
/// met it when the filler of [`full_disk_during_generate`] won the race to the header; here the
/// limit is a file size of 0, so the first write of the temporary fails every time.
#[test]
fn full_disk_at_the_first_bytes_of_the_dataset() {
    let dir = TempDir::new("bi-full-first");
    let cfg = config(
        &dir,
        "c.toml",
        "[dataset]\ndemos = 2\nrollouts = 4\nrnd_demos = 2\n",
    );
    let out = dir.join("out");
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(out.join("dataset.mcap"), b"an earlier dataset\n").expect("w");
    let before = tree(&dir.0);
    let o = run_with_file_limit(0, &force_generate(&cfg, &out));
    fails(
        &o,
        1,
        &[
            "writing the dataset",
            s(&out.join("dataset.mcap")),
            "File too large",
        ],
    );
    unchanged(&dir.0, &before);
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
