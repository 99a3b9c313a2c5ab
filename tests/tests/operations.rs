//! What an operator relies on: a version that names the build, completions, a worker count the
//! machine can hold, a `summary.json` that is the same bytes for one seed, and no temporary left
//! by a killed run after the next one.

use vfaug_tests::{TempDir, generate_json, path_str, stderr, vfaug, write_config};

const SMALL: &str = "[dataset]\ndemos = 4\nrollouts = 6\n";

#[test]
fn version_names_the_commit_and_completions_are_printed() {
    let v = vfaug(&["--version"]);
    assert!(v.status.success(), "{}", stderr(&v));
    let text = String::from_utf8_lossy(&v.stdout);
    assert!(text.starts_with("vfaug 0."), "{text}");
    assert!(text.contains("(commit "), "{text}");
    let c = vfaug(&["completions", "bash"]);
    assert!(c.status.success(), "{}", stderr(&c));
    let script = String::from_utf8_lossy(&c.stdout);
    assert!(
        script.contains("complete") && script.contains("reproduce"),
        "{script}"
    );
}

#[test]
fn workers_above_what_the_machine_holds_are_refused_with_the_bound() {
    let dir = TempDir::new("ops-bound");
    let out = dir.join("big");
    let t0 = std::time::Instant::now();
    let o = vfaug(&[
        "generate",
        "--workers",
        "100000",
        "--out",
        path_str(&out),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("--workers 100000") && err.contains("at most") && err.contains("per core"),
        "{err}"
    );
    assert!(
        t0.elapsed().as_secs() < 10,
        "refused only after {:?}",
        t0.elapsed()
    );
    assert!(!out.exists(), "a refused run wrote {}", out.display());
    let zero = vfaug(&["generate", "--workers", "0", "--out", path_str(&out), "-q"]);
    assert_eq!(zero.status.code(), Some(2), "{}", stderr(&zero));
}

#[test]
fn summary_is_the_same_bytes_on_the_pool_and_in_process_and_run_facts_go_beside_it() {
    let dir = TempDir::new("ops-summary");
    let cfg = write_config(&dir, "small.toml", SMALL);
    let a = generate_json(&cfg, &dir.join("a"), "3", &["--workers", "2"]);
    let b = generate_json(&cfg, &dir.join("b"), "3", &["--in-process"]);
    let read = |d: &str, f: &str| std::fs::read(dir.join(d).join(f)).expect("read");
    assert_eq!(read("a", "summary.json"), read("b", "summary.json"));
    let s: serde_json::Value = serde_json::from_slice(&read("a", "summary.json")).expect("json");
    assert_eq!(s["sha256"], a["sha256"]);
    assert_eq!(s["dataset"], "dataset.mcap");
    assert!(
        s.get("seconds").is_none() && s.get("run_prefix").is_none(),
        "{s}"
    );
    // The run's facts: in run.json, and in --json as before.
    let run: serde_json::Value = serde_json::from_slice(&read("a", "run.json")).expect("json");
    assert_eq!(run["workers"], 2);
    assert!(run["seconds"].as_f64().expect("seconds") > 0.0);
    assert!(
        a["seconds"].as_f64().is_some() && b["workers"] == 0,
        "{a} {b}"
    );
}

#[test]
fn temporaries_of_a_killed_run_are_gone_after_the_next_run() {
    let dir = TempDir::new("ops-temps");
    let cfg = write_config(&dir, "small.toml", SMALL);
    let out = dir.join("k");
    std::fs::create_dir_all(&out).expect("mkdir");
    // What a SIGKILLed coordinator leaves: its pid is no longer running (a pid above the
    // kernel's maximum never is), and a live process's temporary, which must stay.
    let dead = out.join(".dataset.mcap.4194999.tmp");
    let live = out.join(format!(".dataset.mcap.{}.tmp", std::process::id()));
    std::fs::write(&dead, b"partial").expect("write");
    std::fs::write(&live, b"in use").expect("write");
    generate_json(&cfg, &out, "3", &["--workers", "2", "--force"]);
    assert!(!dead.exists(), "the dead run's temporary is still there");
    assert!(live.exists(), "a live process's temporary was removed");
    assert!(out.join("dataset.mcap").exists());
}

/// Every file under /dev/shm, iceoryx2's root (all of it, nested node directories included) and
/// the temp directory whose name holds `needle` — listed here, not by the code that cleans up.
fn files_holding(needle: &str) -> Vec<std::path::PathBuf> {
    fn walk(dir: &std::path::Path, needle: &str, depth: usize, out: &mut Vec<std::path::PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().contains(needle) {
                out.push(p.clone());
            }
            if depth > 0 && p.is_dir() {
                walk(&p, needle, depth - 1, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(std::path::Path::new("/dev/shm"), needle, 0, &mut out);
    walk(std::path::Path::new("/tmp/iceoryx2"), needle, 4, &mut out);
    walk(&std::env::temp_dir(), needle, 0, &mut out);
    out
}

/// Processes whose command line holds `needle` (the run's prefix is on every worker's).
fn processes_holding(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline"))
            && String::from_utf8_lossy(&cmd).contains(needle)
        {
            out.push(pid);
        }
    }
    out
}

#[test]
fn sigint_or_sigterm_at_any_moment_of_a_run_exits_130_and_leaves_nothing() {
    use std::os::unix::process::ExitStatusExt;
    let dir = TempDir::new("ops-signals");
    let cfg = write_config(&dir, "c.toml", "[dataset]\ndemos = 12\nrollouts = 40\n");
    // From start-up (spawning 8 workers, the handshake) through planning, rollouts and writing.
    let cases: &[(u64, &str, &[&str])] = &[
        (30, "INT", &["--workers", "8"]),
        (300, "TERM", &["--workers", "8"]),
        (1000, "INT", &["--workers", "2"]),
        (3000, "TERM", &["--workers", "2"]),
        (300, "INT", &["--in-process"]),
        (2000, "TERM", &["--in-process"]),
    ];
    for (i, &(ms, sig, placement)) in cases.iter().enumerate() {
        let out = dir.join(&format!("o{i}"));
        let args = vfaug_tests::generate_args(&cfg, &out, "0", placement);
        let mut child = std::process::Command::new(vfaug_tests::bin("vfaug"))
            .args(&args)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("spawn");
        std::thread::sleep(std::time::Duration::from_millis(ms));
        vfaug_tests::signal(child.id(), sig);
        let pid = child.id();
        let st = child.wait().expect("wait");
        let what = format!("SIG{sig} after {ms} ms ({placement:?})");
        let finished = st.success() && out.join("dataset.mcap").exists();
        assert!(
            st.code() == Some(130) || finished || st.signal().is_some(),
            "{what}: {st:?}"
        );
        if !finished {
            assert!(
                !out.join("dataset.mcap").exists(),
                "{what}: a dataset after an abort"
            );
        }
        let temps: Vec<_> = std::fs::read_dir(&out)
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(temps.is_empty(), "{what}: temporaries left: {temps:?}");
        let needle = format!("vfaug_{pid}_");
        let t0 = std::time::Instant::now();
        while !processes_holding(&needle).is_empty() && t0.elapsed().as_secs() < 10 {
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        assert!(
            processes_holding(&needle).is_empty(),
            "{what}: workers outlived the run"
        );
        assert!(
            files_holding(&needle).is_empty(),
            "{what}: left {:?}",
            files_holding(&needle)
        );
    }
}
