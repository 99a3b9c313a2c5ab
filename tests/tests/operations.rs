//! What an operator relies on: a version that names the build, completions, a worker count the
//! machine can hold, a /dev/shm too small refused up front, a `summary.json` that is the
//! same bytes for one seed, and nothing left by a killed run after the next one or `vfaug clean`.

use vfaug_tests::{TempDir, generate_json, path_str, stderr, vfaug, write_config};

const SMALL: &str = "[dataset]\ndemos = 4\nrollouts = 6\n";

/// Held by every test here that starts a pool: a pool's start removes the files of dead runs,
/// and would take those of the run `vfaug_clean_removes_what_a_sigkilled_run_left_and_nothing_else`
/// kills before that test lists them (it failed so in a full suite on a loaded machine).
static POOLS: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn pools() -> std::sync::MutexGuard<'static, ()> {
    POOLS.lock().unwrap_or_else(|e| e.into_inner())
}

#[test]
fn version_names_the_commit_and_completions_are_printed() {
    let v = vfaug(&["--version"]);
    assert!(v.status.success(), "{}", stderr(&v));
    let text = String::from_utf8_lossy(&v.stdout);
    assert!(text.starts_with("vfaug 0."), "{text}");
    assert!(text.contains("(commit "), "{text}");
    for what in [
        "wire protocol 3",
        "dataset format 2",
        "observation/action layout 2",
    ] {
        assert!(text.contains(what), "--version lacks {what:?}: {text}");
    }
    let m = vfaug(&["man"]);
    assert!(m.status.success(), "{}", stderr(&m));
    let page = String::from_utf8_lossy(&m.stdout);
    assert!(
        page.starts_with(".ie") || page.contains(".TH vfaug"),
        "{page}"
    );
    assert!(
        page.contains("reproduce") && page.contains("generate"),
        "{page}"
    );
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
    let _pools = pools();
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
    // The coordinator's own CPU time on the pool is a part of the in-process job's.
    let own = |j: &serde_json::Value| j["coordinator_cpu_seconds"].as_f64().expect("cpu");
    assert!(0.0 < own(&a) && own(&a) < own(&b), "{a} {b}");
    assert!(run["seconds"].as_f64().expect("seconds") > 0.0);
    assert!(
        a["seconds"].as_f64().is_some() && b["workers"] == 0,
        "{a} {b}"
    );
    // What the hypervisor kept of the CPU time asked for: a run's fact, never the dataset's.
    assert!(s.get("cpu_steal_share").is_none(), "{s}");
    if on_linux() {
        let st = run["cpu_steal_share"]
            .as_f64()
            .expect("steal share on Linux");
        assert!((0.0..1.0).contains(&st), "{st}");
    }
}

/// Linux's CPU counters, which the steal shares are read from, are on this machine.
fn on_linux() -> bool {
    std::path::Path::new("/proc/stat").exists()
}

/// A share of CPU time in a bench's JSON: a number in [0, 1) on Linux, absent (null) elsewhere.
fn assert_share(j: &serde_json::Value, key: &str) {
    match j[key].as_f64() {
        Some(x) => assert!((0.0..1.0).contains(&x), "{key} = {x}: {j}"),
        None => assert!(!on_linux() && j[key].is_null(), "{key} missing: {j}"),
    }
}

#[test]
fn benches_report_the_cpu_time_the_hypervisor_kept_beside_their_ratios() {
    let _pools = pools();
    let dir = TempDir::new("ops-bench");
    // Long enough that /proc/stat's 10 ms ticks see the interval: over a shorter one the share
    // is unknown (null), as documented. With 2 episodes, on a fast spell, the environment's run
    // of `bench generate` passed between two ticks and the test failed.
    let sim = vfaug_tests::run_ok(&[
        "bench",
        "sim",
        "--episodes",
        "10",
        "--repeats",
        "1",
        "--json",
        "--quiet",
    ]);
    assert!(sim["env_control_steps_per_s"].as_f64().expect("rate") > 0.0);
    assert_share(&sim, "steal_share");
    let pool = vfaug_tests::run_ok(&[
        "bench",
        "pool",
        "--demos",
        "2",
        "--rollouts",
        "4",
        "--workers",
        "2",
        "--repeats",
        "1",
        "--json",
        "--quiet",
    ]);
    for key in [
        "in_process_steal_share",
        "pool_2_steal_share",
        "parallel_2_steal_share",
    ] {
        assert_share(&pool, key);
    }
    for key in ["pool_2_ratio", "parallel_2_ratio", "spin_2_ratio"] {
        assert!(pool[key].as_f64().expect(key) > 0.0, "{key}: {pool}");
    }
    // With one repeat, the pool's share of the ceiling run by run is the ratio of the medians.
    let of = pool["pool_2_of_ceiling"].as_f64().expect("of ceiling");
    let want =
        pool["pool_2_ratio"].as_f64().expect("r") / pool["parallel_2_ratio"].as_f64().expect("r");
    assert!((of - want).abs() < 1e-9 * want, "{of} vs {want}: {pool}");
    // The coordinator does part of the work (the file), the workers the rest: its CPU time a
    // transition is above zero and below the in-process job's, which does all of it.
    let (coord, whole) = (
        pool["pool_2_coordinator_cpu_us_per_transition"]
            .as_f64()
            .expect("coordinator"),
        pool["in_process_cpu_us_per_transition"]
            .as_f64()
            .expect("in-process"),
    );
    assert!(0.0 < coord && coord < whole, "{coord} vs {whole}: {pool}");
    // The simulation runs in the workers: their CPU time a transition, read from /proc around
    // the run, is above zero there (null where /proc cannot be read).
    match pool["pool_2_worker_cpu_us_per_transition"].as_f64() {
        Some(w) => assert!(w > 0.0, "{w}: {pool}"),
        None => assert!(!on_linux(), "worker CPU missing: {pool}"),
    }
    // Of it, the loop's thread (what bounds the workers one coordinator feeds) is a part.
    let lp = pool["pool_2_coordinator_loop_cpu_us_per_transition"]
        .as_f64()
        .expect("loop");
    assert!(
        0.0 < lp && lp <= coord * 1.001 + 0.1,
        "{lp} vs {coord}: {pool}"
    );
    let feeds = pool["pool_2_workers_one_coordinator_feeds"]
        .as_f64()
        .expect("feeds");
    assert!((feeds - whole / lp).abs() < 1e-6 * feeds, "{feeds}: {pool}");
    let cfg = write_config(&dir, "small.toml", SMALL);
    let g = vfaug_tests::run_ok(&[
        "bench",
        "generate",
        "--config",
        path_str(&cfg),
        "--workers",
        "2",
        "--repeats",
        "1",
        "--sim-episodes",
        "10",
        "--no-reference",
        "--json",
        "--quiet",
    ]);
    for key in [
        "env_steal_share",
        "in_process_steal_share",
        "pool_2_steal_share",
    ] {
        assert_share(&g, key);
    }
}

#[test]
fn temporaries_of_a_killed_run_are_gone_after_the_next_run() {
    let _pools = pools();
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

#[test]
fn sigint_or_sigterm_at_any_moment_of_a_run_exits_130_and_leaves_nothing() {
    let _pools = pools();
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
        // A signal after the dataset's rename (a fast machine at 2 s) lets the run finish: the
        // outputs are all there or none is, never a dataset without its summary.
        if finished {
            assert!(
                out.join("summary.json").exists(),
                "{what}: a dataset without its summary"
            );
        } else {
            assert!(
                !out.join("dataset.mcap").exists() && !out.join("summary.json").exists(),
                "{what}: an output after an abort"
            );
        }
        let temps = vfaug_tests::temporaries(&out);
        assert!(temps.is_empty(), "{what}: temporaries left: {temps:?}");
        let needle = format!("vfaug_{pid}_");
        let t0 = std::time::Instant::now();
        while !vfaug_tests::processes_holding(&needle).is_empty() && t0.elapsed().as_secs() < 10 {
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        assert!(
            vfaug_tests::processes_holding(&needle).is_empty(),
            "{what}: workers outlived the run"
        );
        assert!(
            vfaug_tests::run_files(&needle).is_empty(),
            "{what}: left {:?}",
            vfaug_tests::run_files(&needle)
        );
    }
}

/// Runs `vfaug args` in a mount namespace of its own with a 256 KiB tmpfs on `mount_on`; `None`
/// where this machine does not allow one (no `unshare`, or not privileged).
fn vfaug_with_small_tmpfs(
    mount_on: &std::path::Path,
    args: &[String],
) -> Option<std::process::Output> {
    let probe = std::process::Command::new("unshare")
        .args(["--mount", "--propagation", "private", "true"])
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        eprintln!("skipped: this machine gives no private mount namespace (unshare --mount)");
        return None;
    }
    let script = format!(
        "mount -t tmpfs -o size=256k tmpfs {} && exec \"$0\" \"$@\"",
        mount_on.display()
    );
    let o = std::process::Command::new("unshare")
        .args(["--mount", "--propagation", "private", "sh", "-c", &script])
        .arg(vfaug_tests::bin("vfaug"))
        .args(args)
        .output()
        .expect("unshare");
    Some(o)
}

/// The SIGBUS (exit 135) of a pool in a container's small /dev/shm: refused before anything
/// starts, naming /dev/shm and the size needed; the in-process executor needs none.
#[test]
fn a_small_dev_shm_is_refused_up_front_not_a_sigbus() {
    let _pools = pools();
    let dir = TempDir::new("ops-shm");
    let cfg = write_config(&dir, "small.toml", SMALL);
    let out = dir.join("o");
    let args = vfaug_tests::generate_args(&cfg, &out, "0", &["--workers", "2"]);
    let Some(o) = vfaug_with_small_tmpfs(std::path::Path::new("/dev/shm"), &args) else {
        return;
    };
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("shared memory: /dev/shm has") && err.contains("needs up to"),
        "{err}"
    );
    assert!(!out.exists(), "an output before the check");
    let args = vfaug_tests::generate_args(&cfg, &out, "0", &["--in-process"]);
    let o = vfaug_with_small_tmpfs(std::path::Path::new("/dev/shm"), &args).expect("probed");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("dataset.mcap").exists());
}

/// What a SIGKILLed coordinator leaves (its shared memory, iceoryx2's service, node and
/// per-node files, a partial dataset) is found by the independent listing and removed by
/// `vfaug clean`, which touches nothing of a live process.
#[test]
fn vfaug_clean_removes_what_a_sigkilled_run_left_and_nothing_else() {
    let _pools = pools();
    let dir = TempDir::new("ops-clean");
    let cfg = write_config(&dir, "c.toml", "[dataset]\ndemos = 12\nrollouts = 200\n");
    let out = dir.join("o");
    let args = vfaug_tests::generate_args(&cfg, &out, "0", &["--workers", "2"]);
    let mut child = std::process::Command::new(vfaug_tests::bin("vfaug"))
        .args(&args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    let pid = child.id();
    let needle = format!("vfaug_{pid}_");
    // Until the writer has started (the pool's files exist long before).
    assert!(
        vfaug_tests::wait_for_dataset_temporary(&out, pid),
        "the run wrote no dataset temporary in 60 s"
    );
    vfaug_tests::signal(pid, "KILL");
    let _ = child.wait();
    // Its workers notice the dead coordinator and exit.
    let t0 = std::time::Instant::now();
    while !vfaug_tests::processes_holding(&needle).is_empty() && t0.elapsed().as_secs() < 20 {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let left = vfaug_tests::run_files(&needle);
    assert!(!left.is_empty(), "a SIGKILLed pool left nothing to clean");
    let temps: Vec<_> = std::fs::read_dir(&out)
        .expect("out")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert!(temps.iter().any(|t| t.ends_with(".tmp")), "{temps:?}");
    // A live process's temporary stays.
    let live = out.join(format!(".dataset.mcap.{}.tmp", std::process::id()));
    std::fs::write(&live, b"in use").expect("write");

    let dry = vfaug(&["clean", "--dry-run", "--json", path_str(&out)]);
    assert!(dry.status.success(), "{}", stderr(&dry));
    assert_eq!(
        vfaug_tests::run_files(&needle),
        left,
        "--dry-run removed something"
    );
    let o = vfaug(&["clean", "--json", path_str(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = vfaug_tests::last_json(&o);
    assert!(
        j["dead_runs"]
            .as_array()
            .expect("dead_runs")
            .iter()
            .any(|p| p.as_str().is_some_and(|p| p.starts_with(&needle))),
        "{j}"
    );
    assert_eq!(vfaug_tests::run_files(&needle), Vec::<String>::new());
    let rest: Vec<_> = std::fs::read_dir(&out)
        .expect("out")
        .flatten()
        .map(|e| e.path())
        .collect();
    assert_eq!(rest, vec![live]);
}

/// A cgroup with a CPU quota, for the processes written to `procs`; removed on drop (once they
/// have exited).
struct QuotaGroup {
    dir: std::path::PathBuf,
    procs: std::path::PathBuf,
}

impl QuotaGroup {
    /// `quota_us` of CPU time every `period_us`, under cgroup v1's `cpu` controller or v2's;
    /// `None` where this process cannot make one (not root, no such controller, a v2 group
    /// with processes of its own).
    fn new(quota_us: u64, period_us: u64) -> Option<Self> {
        const PREFIX: &str = "vfaug-test-quota-";
        let name = format!("{PREFIX}{}", std::process::id());
        let v1 = std::path::Path::new("/sys/fs/cgroup/cpu");
        let v2 = std::path::Path::new("/sys/fs/cgroup");
        // Groups a killed test process left (empty once its processes are gone).
        for base in [v1, v2] {
            for e in std::fs::read_dir(base).into_iter().flatten().flatten() {
                let n = e.file_name().to_string_lossy().into_owned();
                if n.strip_prefix(PREFIX)
                    .is_some_and(|pid| !std::path::Path::new(&format!("/proc/{pid}")).exists())
                {
                    let _ = std::fs::remove_dir(e.path());
                }
            }
        }
        // The group and what to write in it, by version.
        let (dir, limits) = if v1.join("cpu.cfs_quota_us").exists() {
            let limits = vec![
                ("cpu.cfs_period_us", period_us.to_string()),
                ("cpu.cfs_quota_us", quota_us.to_string()),
            ];
            (v1.join(&name), limits)
        } else if std::fs::read_to_string(v2.join("cgroup.subtree_control"))
            .is_ok_and(|c| c.split_whitespace().any(|c| c == "cpu"))
        {
            // Only where the root already hands the `cpu` controller down: the test changes
            // nothing of the machine's own groups.
            (
                v2.join(&name),
                vec![("cpu.max", format!("{quota_us} {period_us}"))],
            )
        } else {
            return None;
        };
        std::fs::create_dir(&dir).ok()?;
        // Made: dropped from here on, it is removed again.
        let g = Self {
            procs: dir.join("cgroup.procs"),
            dir,
        };
        for (file, value) in limits {
            std::fs::write(g.dir.join(file), value).ok()?;
        }
        Some(g)
    }
}

impl Drop for QuotaGroup {
    fn drop(&mut self) {
        // A group holding processes (workers still exiting) cannot be removed yet.
        let t0 = std::time::Instant::now();
        while let Err(e) = std::fs::remove_dir(&self.dir) {
            if t0.elapsed().as_secs() >= 5 {
                eprintln!("could not remove {}: {e}", self.dir.display());
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
    }
}

/// A cgroup quota of 1.5 CPUs is two cores: the pool gives shards to two workers. std's
/// `available_parallelism` rounded it down to one, and the main job ran in 3.84–4.23 s where
/// two workers took 2.72–2.91 s. A quota of half a CPU is one core (the quota is read, not
/// ignored). Runs where a cgroup with a quota can be made; elsewhere it says so and passes.
#[test]
fn a_fractional_cpu_quota_rounds_up_to_the_next_core() {
    let _pools = pools();
    if std::thread::available_parallelism().map_or(1, |n| n.get()) < 2 {
        eprintln!("skipped: fewer than two CPUs");
        return;
    }
    for (quota_us, active) in [(150_000, 2), (50_000, 1)] {
        if !active_workers_under_quota(quota_us, active) {
            return;
        }
    }
}

/// Runs a small `generate --workers 2` in a group of `quota_us` every 100 ms and asserts its
/// active workers; `false` (said why) where no such group can be made.
fn active_workers_under_quota(quota_us: u64, active: u64) -> bool {
    let Some(group) = QuotaGroup::new(quota_us, 100_000) else {
        eprintln!("skipped: no cgroup with a CPU quota can be made here");
        return false;
    };
    let dir = TempDir::new("ops-quota");
    let cfg = write_config(&dir, "c.toml", SMALL);
    let args = vfaug_tests::generate_args(&cfg, &dir.join("o"), "0", &["--workers", "2"]);
    // The shell moves itself into the group, then becomes vfaug (its workers follow); 77 when
    // the kernel refuses the move (a container's cgroup rules), which is no failure of ours.
    let o = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!(
            "echo $$ > '{}' || exit 77; exec \"$0\" \"$@\"",
            group.procs.display()
        ))
        .arg(vfaug_tests::bin("vfaug"))
        .args(&args)
        .output()
        .expect("sh");
    if o.status.code() == Some(77) {
        eprintln!("skipped: this process may not move into a cgroup it made");
        return false;
    }
    assert!(o.status.success(), "{}", stderr(&o));
    let j = vfaug_tests::last_json(&o);
    assert_eq!(
        j["active_workers"], active,
        "quota {quota_us} µs / 100 ms: {j}"
    );
    true
}
