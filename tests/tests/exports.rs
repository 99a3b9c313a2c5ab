//! `vfaug export`: the LeRobot v3.0 and Diffusion Policy zarr exports of a generated dataset are
//! read back by pyarrow and zarr-python 2 and compared, value for value, with the MCAP decoded by
//! Python's mcap readers (`tests/py/check_exports.py`); exports are deterministic, refuse to
//! clobber and leave nothing behind on failure.

use std::path::Path;
use vfaug_tests::{
    TempDir, generate_small, last_json, python_check, python_with_mcap, stderr, temporaries, vfaug,
};

fn generate(dir: &TempDir) -> std::path::PathBuf {
    generate_small(dir, "[dataset]\ndemos = 3\nrollouts = 4\n")
}

fn export(file: &Path, format: &str, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "export",
        "--dataset",
        file.to_str().expect("utf-8"),
        "--format",
        format,
        "--out",
        out.to_str().expect("utf-8"),
        "--json",
    ];
    args.extend_from_slice(extra);
    vfaug(&args)
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read_dir").flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).expect("prefix").display().to_string();
                out.push((rel, std::fs::read(&p).expect("read")));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn exports_are_read_back_by_pyarrow_and_zarr_value_for_value() {
    let dir = TempDir::new("exports");
    let f = generate(&dir);
    let (le, z) = (dir.join("le"), dir.join("z"));
    for (fmt, out) in [("lerobot", &le), ("zarr", &z)] {
        let o = export(&f, fmt, out, &[]);
        assert!(o.status.success(), "{fmt}: {}", stderr(&o));
        let j = last_json(&o);
        assert_eq!(j["episodes"], 7, "{fmt}");
        assert!(j["bytes"].as_u64().expect("bytes") > 0);
    }
    // Deterministic: a second export is the same, byte for byte.
    for (fmt, out) in [("lerobot", &le), ("zarr", &z)] {
        let again = dir.join(&format!("{fmt}-again"));
        let o = export(&f, fmt, &again, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(
            files(out) == files(&again),
            "{fmt} export differs between runs"
        );
    }
    let Some(py) = python_with_mcap() else {
        eprintln!("skipped the Python readers: no VFAUG_PYTHON (.ci/run sets it)");
        return;
    };
    let p = python_check(
        &py,
        "check_exports.py",
        &[&f, &le, &z],
        "python readers disagree with vfaug",
    );
    assert_eq!(p["episodes"], 7);
    assert!(p["frames"].as_u64().expect("frames") > 100);
}

#[test]
fn export_refuses_an_existing_output_and_a_bad_dataset() {
    let dir = TempDir::new("export-errors");
    let f = generate(&dir);
    let out = dir.join("z");
    std::fs::create_dir_all(&out).expect("mkdir");
    let o = export(&f, "zarr", &out, &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    let o = export(&f, "zarr", &out, &["--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("meta/episode_ends/.zarray").exists());
    // A truncated dataset: the error names the file, and no output or temporary is left.
    let bytes = std::fs::read(&f).expect("read");
    let bad = dir.join("bad.mcap");
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).expect("write");
    let o = export(&bad, "lerobot", &dir.join("le"), &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("bad.mcap"), "{}", stderr(&o));
    assert!(!dir.join("le").exists());
    let left = temporaries(&dir.0);
    assert!(left.is_empty(), "temporaries left: {left:?}");
}

#[test]
fn robomimic_export_is_read_back_by_h5py_value_for_value() {
    let dir = TempDir::new("export-robomimic");
    let f = generate(&dir);
    let out = dir.join("robomimic/dataset.hdf5");
    let o = export(&f, "robomimic", &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = last_json(&o);
    assert_eq!(
        (j["episodes"].as_u64(), j["files"].as_u64()),
        (Some(7), Some(1))
    );
    assert_eq!(
        j["bytes"].as_u64(),
        std::fs::metadata(&out).ok().map(|m| m.len())
    );
    // Deterministic: a second export is the same file, byte for byte; `--out DIR` holds it as
    // DIR/dataset.hdf5. `--quiet` means what it means for every command (no progress), so the
    // results on stdout are those of a run without it: the summary line, then the JSON.
    let again_dir = dir.join("again");
    let o = export(&f, "robomimic", &again_dir, &["--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out_text = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = out_text.lines().collect();
    assert!(
        lines.len() == 2 && lines[0].starts_with("export robomimic: 7 episodes"),
        "--quiet --json prints the summary line and the JSON: {lines:?}"
    );
    let again = again_dir.join("dataset.hdf5");
    assert!(
        std::fs::read(&out).ok() == std::fs::read(&again).ok(),
        "the robomimic export differs between runs"
    );
    let Some(py) = python_with_mcap() else {
        eprintln!("skipped h5py: no VFAUG_PYTHON (.ci/run sets it)");
        return;
    };
    let p = python_check(
        &py,
        "check_robomimic.py",
        &[&f, &out],
        "h5py disagrees with vfaug",
    );
    assert_eq!(p["episodes"], 7);
    assert_eq!(
        p["masks"]["valid"], 0,
        "7 episodes hold none out (every tenth)"
    );
    assert!(p["values"].as_u64().expect("values") > 1000);
}

#[test]
fn robomimic_export_refuses_a_directory_an_existing_file_and_a_bad_dataset() {
    let dir = TempDir::new("export-robomimic-errors");
    let f = generate(&dir);
    let named = dir.join("x.hdf5");
    std::fs::create_dir_all(&named).expect("mkdir");
    let o = export(&f, "robomimic", &named, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is a directory"), "{}", stderr(&o));
    let o = export(&f, "robomimic", &dir.0, &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    let out = dir.join("d.hdf5");
    std::fs::write(&out, b"keep me").expect("write");
    let o = export(&f, "robomimic", &out, &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).expect("read"), b"keep me");
    // A truncated dataset: the error names it, the old file stays, no temporary is left.
    let bytes = std::fs::read(&f).expect("read");
    let bad = dir.join("bad.mcap");
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).expect("write");
    let o = export(&bad, "robomimic", &out, &["--force"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("bad.mcap"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).expect("read"), b"keep me");
    let left = temporaries(&dir.0);
    assert!(left.is_empty(), "temporaries left: {left:?}");
}
