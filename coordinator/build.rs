//! Records the commit the binary was built from, for `vfaug --version`: `VFAUG_GIT_COMMIT` if
//! set (a container build without `.git`), else `git rev-parse`, else "unknown".

use std::path::PathBuf;
use std::process::Command;

/// The package's directory, as cargo gives it to this run of the script. Not `env!`: that is
/// the directory the script was compiled in, and cargo reuses a compiled build script across
/// checkouts that share a target directory (same package, same hash). A clone built into
/// main's target and then deleted left its path in the script; git then ran in a missing
/// directory, and main's `--version` said "commit unknown" (seen on 2026-12-22 and 2026-12-24).
fn manifest_dir() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."))
}

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(manifest_dir())
        .output()
        .ok()?;
    let s = String::from_utf8_lossy(&out.stdout).trim().to_string();
    (out.status.success() && !s.is_empty()).then_some(s)
}

fn main() {
    println!("cargo:rerun-if-env-changed=VFAUG_GIT_COMMIT");
    let commit = std::env::var("VFAUG_GIT_COMMIT")
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| git(&["rev-parse", "--short=12", "HEAD"]))
        .unwrap_or_else(|| "unknown".into());
    // Rebuild when HEAD moves (a commit or a checkout), not on every change of the index.
    let git_dir = git(&["rev-parse", "--absolute-git-dir"]);
    if commit == "unknown" {
        // A path that never exists makes cargo run this script on every build, so an
        // "unknown" from a moment git failed does not stick: with only the env line above it
        // did, until build.rs was touched. The price is a rebuild of this crate on every
        // build while git cannot answer, so say so.
        println!(
            "cargo:warning=vfaug: the git commit is unknown (no git, or git refused {}); this \
             crate rebuilds on every build until it is known or VFAUG_GIT_COMMIT is set",
            manifest_dir().display()
        );
        println!(
            "cargo:rerun-if-changed={}",
            manifest_dir().join(".vfaug-commit-unknown").display()
        );
    }
    if let Some(dir) = git_dir {
        println!("cargo:rerun-if-changed={dir}/HEAD");
        println!("cargo:rerun-if-changed={dir}/packed-refs");
        if let Some(r) = git(&["symbolic-ref", "-q", "HEAD"]) {
            println!("cargo:rerun-if-changed={dir}/{r}");
        }
    }
    println!("cargo:rustc-env=VFAUG_COMMIT={commit}");
}
