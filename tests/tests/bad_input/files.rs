//! Input files: demo files (`.vfe`), datasets (`.mcap`) and policy checkpoints, missing, truncated or corrupted.

use crate::common::*;
use std::path::Path;
use vfaug_tests::TempDir;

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

// Train on a file that is neither format named only the episode-file format ("not a
// valid vfaug episode file: only 3 bytes, too short for the VFAUGEPS header"), as if a dataset
// had been impossible.
#[test]
fn a_file_that_is_neither_a_dataset_nor_an_episode_file_is_named_as_neither() {
    let dir = TempDir::new("bi-neither");
    let f = dir.join("notes.txt");
    std::fs::write(&f, b"some notes, not data\n").expect("write");
    let fs = f.to_str().expect("utf-8");
    let out = dir.join("m");
    let args = [
        "train",
        "--dataset",
        fs,
        "--out",
        out.to_str().expect("utf-8"),
        "-q",
    ];
    fails(
        &run(&args),
        1,
        &[fs, "neither a vfaug dataset", "nor an episode file"],
    );
    // Nothing left behind: no checkpoint, and not the output directory train created to check
    // it could write there (it stayed, empty, after the error).
    assert!(!out.exists(), "{} left behind", out.display());
}
