//! `vfaug serve` with `submit`, `status` and `cancel`: jobs survive a SIGKILL of the daemon and
//! still produce the file `vfaug generate` writes; SIGTERM drains and exits 0; no worker
//! processes outlive the daemon.

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use vfaug_tests::{
    TempDir, alive, bin, last_json, run_files, signal, stderr, vfaug, wait_for_workers,
};

/// Two jobs of different sizes and seeds; units of 4 items so a kill lands between commits.
const JOB_A: &str = "[run]\nseed = 3\n[dataset]\ndemos = 6\nrollouts = 24\n";
const JOB_B: &str = "[dataset]\ndemos = 5\nrollouts = 8\n";

use vfaug_tests::path_str as s;

fn start_daemon(state: &Path) -> Child {
    Command::new(bin("vfaug"))
        .args(["serve", "--state-dir", s(state), "--workers", "2"])
        .args(["--unit-items", "4", "--render-threads", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn vfaug serve")
}

/// Waits until the daemon answers on its socket.
fn wait_up(state: &Path) {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(20) {
        if vfaug(&["status", "--state-dir", s(state)]).status.success() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("vfaug serve did not come up on {}", state.display());
}

fn status(state: &Path) -> Vec<serde_json::Value> {
    let o = vfaug(&["status", "--state-dir", s(state), "--json"]);
    assert!(o.status.success(), "status: {}", stderr(&o));
    last_json(&o)["jobs"].as_array().expect("jobs").clone()
}

fn job<'a>(jobs: &'a [serde_json::Value], id: &str) -> &'a serde_json::Value {
    jobs.iter()
        .find(|j| j["job"] == id)
        .expect("the job is listed")
}

fn submit(state: &Path, file: &Path, extra: &[&str]) -> String {
    let mut a = vec!["submit", s(file), "--state-dir", s(state), "--json"];
    a.extend_from_slice(extra);
    let o = vfaug(&a);
    assert!(o.status.success(), "submit: {}", stderr(&o));
    last_json(&o)["job"].as_str().expect("job id").to_string()
}

fn direct_sha(dir: &TempDir, cfg: &Path, name: &str, extra: &[&str]) -> String {
    let out = dir.join(name);
    let mut a = vec![
        "generate",
        "--config",
        s(cfg),
        "--out",
        s(&out),
        "--in-process",
        "--json",
        "-q",
    ];
    a.extend_from_slice(extra);
    let o = vfaug(&a);
    assert!(o.status.success(), "generate: {}", stderr(&o));
    let sha = last_json(&o)["sha256"].as_str().expect("sha").to_string();
    assert_eq!(sha.len(), 64);
    sha
}

fn wait_done(state: &Path, ids: &[&str], limit: Duration) -> Vec<serde_json::Value> {
    let t0 = Instant::now();
    loop {
        let jobs = status(state);
        if ids.iter().all(|id| job(&jobs, id)["state"] == "done") {
            return jobs;
        }
        for id in ids {
            let st = &job(&jobs, id)["state"];
            assert!(
                st != "failed" && st != "cancelled",
                "{id}: {:?}",
                job(&jobs, id)
            );
        }
        assert!(t0.elapsed() < limit, "jobs not done in {limit:?}: {jobs:?}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn assert_gone(pids: &[u32]) {
    let t0 = Instant::now();
    while pids.iter().any(|&p| alive(p)) && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    for &p in pids {
        assert!(!alive(p), "worker {p} outlived its daemon");
    }
}

#[test]
fn jobs_survive_a_sigkill_of_the_daemon_and_match_direct_generate_runs() {
    let dir = TempDir::new("serve-kill");
    let state = dir.join("state");
    let (a, b) = (dir.join("a.toml"), dir.join("b.toml"));
    std::fs::write(&a, JOB_A).expect("job a");
    std::fs::write(&b, JOB_B).expect("job b");
    let mut d = start_daemon(&state);
    wait_up(&state);
    // Only the owner reaches the queue.
    let mode = |p: &Path| std::fs::metadata(p).expect("meta").permissions().mode() & 0o777;
    assert_eq!(mode(&state), 0o700);
    assert_eq!(mode(&state.join("serve.sock")), 0o600);
    let ja = submit(&state, &a, &[]);
    let jb = submit(&state, &b, &["--seed", "8", "--variant", "w-aug"]);
    assert_ne!(ja, jb);
    // A bad job file is refused with the configuration error's exit code.
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[dataset]\ndemoz = 3\n").expect("bad");
    let o = vfaug(&["submit", s(&bad), "--state-dir", s(&state)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("demoz"), "{}", stderr(&o));

    // Kill the daemon once job A has committed some units but is not finished.
    let workers = wait_for_workers(d.id(), 2);
    assert_eq!(workers.len(), 2, "the warm pool's workers");
    let t0 = Instant::now();
    loop {
        let jobs = status(&state);
        let p = &job(&jobs, &ja)["progress"];
        if p["units"].as_u64().unwrap_or(0) >= 2 && p["phase"] == "rollouts" {
            break;
        }
        assert_ne!(
            job(&jobs, &ja)["state"],
            "done",
            "job A finished before the kill"
        );
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no progress: {jobs:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let killed = d.id();
    signal(killed, "KILL");
    let _ = d.wait();
    assert_gone(&workers);
    let units = std::fs::read_dir(state.join("jobs").join(&ja).join("units"))
        .expect("committed units on disk")
        .count();
    assert!(units > 0);

    // Restart: both jobs complete, A resumed from its committed units.
    let mut d = start_daemon(&state);
    wait_up(&state);
    let jobs = wait_done(&state, &[&ja, &jb], Duration::from_secs(300));
    let (da, db) = (job(&jobs, &ja), job(&jobs, &jb));
    assert!(
        da["units_replayed"].as_u64().expect("replayed") > 0,
        "job A resumed, not recomputed: {da}"
    );
    assert_eq!(
        da["sha256"],
        direct_sha(&dir, &a, "direct-a", &[]),
        "job A == vfaug generate"
    );
    assert_eq!(
        db["sha256"],
        direct_sha(&dir, &b, "direct-b", &["--seed", "8"]),
        "job B == vfaug generate"
    );
    assert_eq!(
        std::fs::read(da["dataset"].as_str().expect("dataset")).expect("served"),
        std::fs::read(dir.join("direct-a/dataset.mcap")).expect("direct"),
    );
    let v = vfaug(&["verify", da["dataset"].as_str().expect("dataset")]);
    assert!(v.status.success(), "{}", stderr(&v));

    // SIGTERM drains: exit 0, no workers left, the socket removed.
    let workers = wait_for_workers(d.id(), 2);
    signal(d.id(), "TERM");
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = d.try_wait().expect("wait") {
            break st;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "no exit after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let err = d.stderr.take().map(std::io::read_to_string);
    assert!(status.success(), "exit {status:?}: {err:?}");
    assert_gone(&workers);
    assert!(!state.join("serve.sock").exists());
    // No shared-memory files of either daemon: the restarted one cleaned the killed one's.
    for pid in [killed, d.id()] {
        let left = run_files(&format!("vfaug_{pid}_"));
        assert!(left.is_empty(), "files of daemon {pid} remain: {left:?}");
    }
}

#[test]
fn sigterm_mid_job_drains_and_cancel_stops_a_job() {
    let dir = TempDir::new("serve-term");
    let state = dir.join("state");
    let a = dir.join("a.toml");
    std::fs::write(&a, JOB_A).expect("job a");
    let mut d = start_daemon(&state);
    wait_up(&state);
    // A second daemon on the same state dir is refused by the first one's lock, and the first
    // keeps its socket.
    let second = start_daemon(&state)
        .wait_with_output()
        .expect("second daemon");
    assert!(!second.status.success(), "two daemons on one state dir");
    let err = stderr(&second);
    assert!(
        err.contains("already running") && err.contains("serve.lock"),
        "{err}"
    );
    assert!(
        vfaug(&["status", "--state-dir", s(&state)])
            .status
            .success()
    );
    let ja = submit(&state, &a, &[]);
    let jc = submit(&state, &a, &["--seed", "99"]);
    // Cancel the queued second job before it starts.
    let o = vfaug(&["cancel", &jc, "--state-dir", s(&state)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t0 = Instant::now();
    loop {
        let jobs = status(&state);
        if job(&jobs, &ja)["progress"]["units"].as_u64().unwrap_or(0) >= 1 {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no progress: {jobs:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    signal(d.id(), "TERM");
    let st = d.wait().expect("wait");
    assert!(st.success(), "SIGTERM drains and exits 0: {st:?}");
    let units = state.join("jobs").join(&ja).join("units");
    // Nothing half-written: every unit's .vfe has its .json commit marker.
    for e in std::fs::read_dir(&units).into_iter().flatten().flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "vfe") {
            assert!(
                p.with_extension("json").exists(),
                "{} uncommitted",
                p.display()
            );
        }
    }
    let mut d = start_daemon(&state);
    wait_up(&state);
    let jobs = wait_done(&state, &[&ja], Duration::from_secs(300));
    assert_eq!(
        job(&jobs, &ja)["sha256"],
        direct_sha(&dir, &a, "direct", &[])
    );
    let t0 = Instant::now();
    while job(&status(&state), &jc)["state"] != "cancelled" {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "{:?}",
            status(&state)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        !state
            .join("jobs")
            .join(&jc)
            .join("out/dataset.mcap")
            .exists()
    );
    signal(d.id(), "TERM");
    assert!(d.wait().expect("wait").success());
}

/// DAgger rounds through every path. A regression: the shards' and the service's plan had no
/// on-policy phase and ran plain field rollouts instead, so `field.strategy = "on-policy"` gave
/// another dataset sharded or served than from `vfaug generate`.
#[test]
fn on_policy_strategy_gives_one_file_unsharded_sharded_and_served() {
    const ON_POLICY: &str = "[dataset]\ndemos = 4\nrollouts = 6\n\n[field]\nstrategy = \
                             \"on-policy\"\n\n[field.on_policy]\nrounds = 2\nepochs = 2\n";
    let dir = TempDir::new("serve-on-policy");
    let cfg = dir.join("op.toml");
    std::fs::write(&cfg, ON_POLICY).expect("config");
    let direct = direct_sha(&dir, &cfg, "direct", &["--seed", "4"]);

    // Two shards (one in-process, one on the pool) and their merge.
    for (i, ex) in [["--in-process", ""], ["--workers", "2"]]
        .iter()
        .enumerate()
    {
        let out = dir.join(&format!("s{i}"));
        let idx = i.to_string();
        let mut a = vec![
            "generate",
            "--config",
            s(&cfg),
            "--seed",
            "4",
            "--out",
            s(&out),
            "--shard-index",
            &idx,
            "--shard-count",
            "2",
            "--json",
            "-q",
        ];
        a.extend(ex.iter().filter(|x| !x.is_empty()));
        let o = vfaug(&a);
        assert!(o.status.success(), "shard {i}: {}", stderr(&o));
        let j = last_json(&o);
        assert_eq!(j["phases"][1]["phase"], "on-policy", "{j}");
        assert_eq!(j["phases"][1]["mode"], "deferred", "{j}");
    }
    let merged = dir.join("merged");
    let o = vfaug(&[
        "merge",
        s(&dir.join("s1")),
        s(&dir.join("s0")),
        "--out",
        s(&merged),
        "--in-process",
        "--json",
    ]);
    assert!(o.status.success(), "merge: {}", stderr(&o));
    let mj = last_json(&o);
    assert_eq!(
        mj["sha256"].as_str(),
        Some(direct.as_str()),
        "merge == generate"
    );
    assert_eq!(
        mj["items_computed_by_merge"], 6,
        "the merge ran both rounds"
    );

    // The service, one round per unit.
    let state = dir.join("state");
    let mut d = start_daemon(&state);
    wait_up(&state);
    let id = submit(&state, &cfg, &["--seed", "4"]);
    let jobs = wait_done(&state, &[&id], Duration::from_secs(300));
    assert_eq!(
        job(&jobs, &id)["sha256"].as_str(),
        Some(direct.as_str()),
        "serve == generate"
    );
    let units = job(&jobs, &id)["units_computed"].as_u64().expect("units");
    assert!(
        units >= 3,
        "the demonstrations and one unit per round: {units}"
    );
    signal(d.id(), "TERM");
    let st = d.wait().expect("wait");
    assert!(st.success(), "{st:?}");
}
