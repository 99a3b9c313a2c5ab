//! The Python package (`python/`): built with maturin into the test venv, then its pytest suite
//! (`python/tests`), which checks the Gymnasium environment against this build's `vfaug eval`
//! episode by episode. Skipped where the venv or maturin is missing (`.ci/run` installs both, so
//! CI always runs it).

use std::path::PathBuf;
use std::process::Command;
use vfaug_tests::{bin, python_with_mcap};

#[test]
fn python_package_builds_with_maturin_and_its_tests_pass_against_vfaug_eval() {
    let Some(py) = python_with_mcap() else {
        eprintln!("skipped: no Python venv (VFAUG_PYTHON or target/py)");
        return;
    };
    let venv_bin = py.parent().map(PathBuf::from).expect("the venv's bin dir");
    let maturin = venv_bin.join("maturin");
    if !maturin.exists() {
        eprintln!(
            "skipped: {} is missing (pip install maturin)",
            maturin.display()
        );
        return;
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let venv = venv_bin.parent().expect("the venv").to_path_buf();
    let path = format!(
        "{}:{}",
        venv_bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let out = Command::new(&maturin)
        .args(["develop", "--quiet", "-m"])
        .arg(root.join("python/Cargo.toml"))
        .env("VIRTUAL_ENV", &venv)
        .env("PATH", &path)
        .output()
        .expect("run maturin");
    assert!(
        out.status.success(),
        "maturin develop failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(&py)
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(root.join("python/tests"))
        .env("VFAUG_BIN", bin("vfaug"))
        .env("PATH", &path)
        .output()
        .expect("run pytest");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "pytest failed:\n{text}");
    eprintln!("{text}");
}
