//! Records the commit the binary was built from, for `vfaug --version`: `VFAUG_GIT_COMMIT` if
//! set (a container build without `.git`), else `git rev-parse`, else "unknown".

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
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
    if commit == "unknown" || git_dir.is_none() {
        // A path that never exists makes cargo run this script on every build, so an
        // "unknown" from a moment git failed does not stick: with only the env line above it
        // did, and a release build said "commit unknown" until build.rs was touched.
        println!(
            "cargo:rerun-if-changed={}/.vfaug-commit-unknown",
            env!("CARGO_MANIFEST_DIR")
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
