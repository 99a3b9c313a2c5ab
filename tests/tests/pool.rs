//! The worker pool between real processes over iceoryx2: the same dataset for any worker count
//! and any fault schedule (SIGKILL, SIGSTOP), backpressure instead of drops, isolation between
//! runs, and clean exits (no processes, no shared-memory files) — also when the coordinator is
//! killed.

use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};
use vfaug_protocol::{Domain, Rng};
use vfaug_tests::{
    TempDir, alive, bin, children_named, cpu_ticks, generate_args, last_json, run_files, signal,
    stderr, wait_for_dataset_temporary, wait_for_workers, write_config,
};
use vfaug_worker::procs::{self, Sig};

/// Big enough that faults land mid-run: 24 demos + 96 rollouts.
const CONFIG: &str = "[dataset]\ndemos = 24\nrollouts = 96\n";

/// Writes the config once per directory. (Rewriting it for every run let a starting run read
/// a file another test had just truncated: an empty config is the valid default, 700
/// trajectories, and a "different" dataset.)
fn generate_cmd(dir: &TempDir, name: &str, extra: &[&str]) -> Command {
    let cfg = write_config(dir, "pool.toml", CONFIG);
    let mut c = Command::new(bin("vfaug"));
    c.args(generate_args(&cfg, &dir.join(name), "21", extra))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn finish(child: Child) -> (Output, serde_json::Value) {
    let out = child.wait_with_output().expect("wait");
    assert!(out.status.success(), "generate failed: {}", stderr(&out));
    let j = last_json(&out);
    (out, j)
}

/// The fault-free in-process reference, computed once: its sha256, wall time and CPU time (s).
fn reference_run() -> &'static (String, Duration, f64) {
    static REF: OnceLock<(String, Duration, f64)> = OnceLock::new();
    REF.get_or_init(|| {
        let dir = TempDir::new("pool-ref");
        let t0 = Instant::now();
        let child = generate_cmd(&dir, "ref", &["--in-process"])
            .spawn()
            .expect("spawn");
        let (_, j) = finish(child);
        assert_eq!(j["trajectories"], 120);
        let cpu = j["coordinator_cpu_seconds"].as_f64().expect("cpu seconds");
        (
            j["sha256"].as_str().expect("sha").to_string(),
            t0.elapsed(),
            cpu,
        )
    })
}

/// The reference's sha256.
fn reference() -> &'static str {
    &reference_run().0
}

fn assert_clean(j: &serde_json::Value, workers_seen: &[u32]) {
    let prefix = j["run_prefix"].as_str().expect("run_prefix");
    let left = run_files(prefix);
    assert!(left.is_empty(), "files of the run remain: {left:?}");
    for &pid in workers_seen {
        assert!(!alive(pid), "worker {pid} outlived its run");
    }
}

/// The pause [`under_way`] takes after the writer has started: a tenth of the in-process
/// reference's time. Called before the run is spawned, since the reference is itself a run.
fn under_way_pause() -> Duration {
    reference_run().1.mul_f64(0.1)
}

/// Returns once the run writing to `out` is under way: its writer has started (the dataset's
/// temporary exists), and `pause` (from [`under_way_pause`]) has passed since. Fixed waits (300-500 ms after the workers
/// appeared) outlived a run of 0.5 s here, and the fault hit a finished run.
fn under_way(out: &std::path::Path, pid: u32, pause: Duration) {
    assert!(
        wait_for_dataset_temporary(out, pid),
        "run {pid} wrote no dataset temporary in {}",
        out.display()
    );
    std::thread::sleep(pause);
}

/// Runs `generate` on the pool, calling `during(coordinator pid, elapsed, worker pids)` between
/// polls 20 ms apart while it runs; returns its JSON and every worker pid seen.
fn run_pool(
    dir: &TempDir,
    name: &str,
    extra: &[&str],
    envs: &[(&str, &str)],
    mut during: impl FnMut(u32, Duration, &[u32]),
) -> (serde_json::Value, Vec<u32>) {
    let mut cmd = generate_cmd(dir, name, extra);
    for (k, v) in envs {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().expect("spawn");
    let pid = child.id();
    let t0 = Instant::now();
    let mut seen = Vec::new();
    while child.try_wait().expect("try_wait").is_none() {
        let now = children_named(pid, "vfaug-worker");
        for p in &now {
            if !seen.contains(p) {
                seen.push(*p);
            }
        }
        during(pid, t0.elapsed(), &now);
        std::thread::sleep(Duration::from_millis(20));
    }
    let (_, j) = finish(child);
    (j, seen)
}

#[test]
fn same_sha256_in_process_and_with_1_2_4_workers() {
    let want = reference();
    let dir = TempDir::new("pool-counts");
    let cores = vfaug_coordinator::util::cpu::cores();
    // With more workers than cores one a core takes shards (the rest are spares) unless
    // `--oversubscribe`: both, so 4 workers interleave on any machine.
    for (w, over) in [("1", false), ("2", false), ("4", false), ("4", true)] {
        let mut args = vec!["--workers", w];
        args.extend(over.then_some("--oversubscribe"));
        let name = format!("w{w}{}", if over { "o" } else { "" });
        let (j, seen) = run_pool(&dir, &name, &args, &[], |_, _, _| {});
        assert_eq!(j["sha256"], want, "workers {w}");
        let n: usize = w.parse().expect("n");
        assert_eq!(j["workers"], n);
        let active = if over { n } else { n.min(cores) };
        assert_eq!(j["active_workers"], active, "{args:?} on {cores} cores");
        assert_eq!(j["redispatched"], 0);
        assert_eq!(j["rejected_messages"], 0);
        // Every item succeeds here, so a pool that dispatches no further than its keep-n
        // target needs computes nothing it throws away (it used to: up to 16 items a phase).
        assert_eq!(j["stale_messages"], 0, "workers {w}: work past the target");
        assert!(j["transitions_per_s"].as_f64().expect("rate") > 0.0);
        // Where a pool's time goes: the jobs inside the run, and the workers' idle time inside
        // the jobs (each worker waits at least for its first order), at most all of it.
        let (wall, jobs) = (
            j["seconds"].as_f64().expect("s"),
            j["executor_seconds"].as_f64().expect("s"),
        );
        let idle = j["worker_idle_seconds"].as_f64().expect("idle");
        assert!(
            0.0 < jobs && jobs <= wall,
            "workers {w}: jobs {jobs} s of {wall} s"
        );
        let a = active as f64;
        assert!(
            0.0 < idle && idle <= a * jobs,
            "workers {w}: idle {idle} s of {a} x {jobs} s"
        );
        assert_clean(&j, &seen);
    }
}

/// Rollouts start from the demonstrations' saved states (`vfaug_worker::starts`; on the pool a
/// worker restores snapshots another worker saved) instead of replaying the demonstration's
/// prefix. The reference and the runs above use them; the replaying runs must give the very
/// same bytes, in-process and on the pool.
#[test]
fn saved_rollout_starts_give_the_replayed_dataset_in_process_and_on_the_pool() {
    let want = reference();
    let dir = TempDir::new("pool-replay");
    for (name, extra) in [
        ("r0", &["--in-process"][..]),
        ("r2", &["--workers", "2"][..]),
    ] {
        let (j, seen) = run_pool(
            &dir,
            name,
            extra,
            &[("VFAUG_REPLAY_STARTS", "1")],
            |_, _, _| {},
        );
        assert_eq!(j["sha256"], want, "replayed starts, {extra:?}");
        if name == "r2" {
            assert_clean(&j, &seen);
        }
    }
}

#[test]
fn worker_sigkill_at_random_moments_gives_the_same_dataset() {
    let want = reference();
    let dir = TempDir::new("pool-kill");
    let mut rng = Rng::for_item(1, Domain::Eval, &[99]);
    // Moments within the first quarter or so of the in-process time (3 workers take about
    // 40 % of it): fixed milliseconds (150-1350) outlived the run once a debug-build run got
    // faster (0.7 s), and only one kill landed.
    let ref_ms = reference_run().1.as_secs_f64() * 1e3;
    let mut at: Vec<u64> = (0..4)
        .map(|_| (ref_ms * (0.03 + 0.22 * rng.unit())) as u64)
        .collect();
    at.sort_unstable();
    let mut kills = 0;
    // Each worker's CPU ticks at the last polls: a victim is one whose CPU time grew within
    // the last 3 polls (60 ms), once the run's writer has started (the dataset's temporary
    // exists, so shards are out), i.e. one computing an item that is then redispatched. A
    // victim drawn from all workers was, on a fast CI run (0.7 s), 4 times one that was still
    // starting or waiting between the phases, and nothing was redispatched. A kill that reached
    // no process is not counted. (Under `cargo test --release` the run may be too short for 2.)
    let mut ticks: Vec<(u32, std::collections::VecDeque<u64>)> = Vec::new();
    // Every one of the 3 takes shards (on 2 cores one would stand by as a spare, and a kill of
    // it would redispatch nothing).
    let args = ["--workers", "3", "--oversubscribe"];
    let out = dir.join("k");
    let (j, seen) = run_pool(&dir, "k", &args, &[], |_, t, workers| {
        ticks.retain(|(p, _)| workers.contains(p));
        for &p in workers {
            let now = cpu_ticks(p).unwrap_or(0);
            match ticks.iter_mut().find(|(q, _)| *q == p) {
                Some((_, h)) => {
                    h.push_back(now);
                    if h.len() > 4 {
                        h.pop_front();
                    }
                }
                None => ticks.push((p, [now].into())),
            }
        }
        let busy: Vec<u32> = ticks
            .iter()
            .filter(|(_, h)| h.len() == 4 && h.back() > h.front())
            .map(|(p, _)| *p)
            .collect();
        if kills < at.len()
            && t.as_millis() as u64 >= at[kills]
            && !busy.is_empty()
            && vfaug_tests::has_dataset_temporary(&out)
        {
            let victim = busy[(rng.unit() * busy.len() as f64) as usize % busy.len()];
            if procs::send(victim, Sig::Kill) {
                kills += 1;
                ticks.retain(|(p, _)| *p != victim);
            }
        }
    });
    eprintln!("killed {kills} workers; summary {j}");
    assert!(kills >= 2, "the run ended before the faults ({kills})");
    assert_eq!(j["sha256"], want, "same dataset despite {kills} SIGKILLs");
    assert!(j["redispatched"].as_u64().expect("n") >= 1, "{j}");
    assert!(
        j["workers_started"].as_u64().expect("n") > 3,
        "a restart happened"
    );
    assert_clean(&j, &seen);
}

/// The first CPU this process may run on (`/proc/self/status`'s `Cpus_allowed_list`, e.g.
/// "0-3,8"), for `taskset`.
fn first_allowed_cpu() -> String {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let list = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .expect("Cpus_allowed_list");
    let first = list.trim().split([',', '-']).next().expect("a CPU");
    first.to_string()
}

/// Clock ticks a second of `/proc/PID/stat` (`getconf CLK_TCK`; 100 on Linux).
fn clock_ticks() -> u64 {
    Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8_lossy(&o.stdout).trim().parse().ok())
        .unwrap_or(100)
}

/// More workers than cores: one a core takes shards and the others stand by. When the active
/// worker is killed the spare takes its shards over, and the dataset is the same. The run is
/// held to one core (`taskset`), so on any machine 2 workers are one active and one spare.
#[test]
fn a_spare_worker_takes_over_when_the_active_one_is_killed() {
    let want = reference();
    let dir = TempDir::new("pool-spare");
    let cfg = write_config(&dir, "pool.toml", CONFIG);
    let mut cmd = Command::new("taskset");
    cmd.args(["-c", &first_allowed_cpu()])
        .arg(bin("vfaug"))
        .args(generate_args(
            &cfg,
            &dir.join("sp"),
            "21",
            &["--workers", "2"],
        ))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // The kill once the active worker has done 55 % of the in-process job's CPU time: the
    // first 40 % or so are the demonstrations, so it lands in the rollouts, where the spare,
    // once it has shards, mostly keeps them (a busy worker is refilled before an idle one is
    // woken; only if it ever runs out of shards does the restarted worker get the next). By CPU
    // time, not wall time: other tests share the core.
    let hz = clock_ticks();
    let at_ticks = (0.55 * reference_run().2 * hz as f64) as u64;
    let mut child = cmd.spawn().expect("spawn taskset");
    let pid = child.id();
    let mut seen = Vec::new();
    // (the killed active worker, the spare and its CPU ticks then, its ticks last seen)
    let mut kill: Option<(u32, u32, u64, u64)> = None;
    while child.try_wait().expect("try_wait").is_none() {
        let now = children_named(pid, "vfaug-worker");
        for p in &now {
            if !seen.contains(p) {
                seen.push(*p);
            }
        }
        match kill {
            None if now.len() == 2 => {
                let ticks: Vec<u64> = now.iter().map(|&p| cpu_ticks(p).unwrap_or(0)).collect();
                let (a, s) = if ticks[0] >= ticks[1] { (0, 1) } else { (1, 0) };
                if ticks[a] >= at_ticks {
                    signal(now[a], "KILL");
                    kill = Some((now[a], now[s], ticks[s], ticks[s]));
                }
            }
            Some((_, spare, _, ref mut last)) => {
                if let Some(t) = cpu_ticks(spare) {
                    *last = t;
                }
            }
            None => {}
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let (_, j) = finish(child);
    let (victim, spare, before, after) = kill.expect("the run ended before the kill");
    eprintln!("killed {victim}; spare {spare} {before} -> {after} ticks; summary {j}");
    assert_eq!(j["sha256"], want, "the same dataset after the kill");
    assert_eq!(
        (j["workers"].as_u64(), j["active_workers"].as_u64()),
        (Some(2), Some(1))
    );
    assert!(j["redispatched"].as_u64().expect("n") >= 1, "{j}");
    // Idle, a spare only heartbeats (5 a second, microseconds each): 20 ms of CPU is work. The
    // shards redispatched to it are about that (2 shards of 2 rollouts, 24 ms here); whether it
    // also keeps the later ones depends on whether the restarted worker is ready first when it
    // runs dry (1 of 22 runs with a CPU hog: 2 ticks, otherwise 11-24), which is not the claim.
    // 50 ms was required before, and failed that once.
    assert!(
        after >= before + (hz / 50).max(1),
        "the spare did not take over: {before} -> {after} ticks"
    );
    assert_clean(&j, &seen);
}

#[test]
fn worker_sigstop_hang_is_detected_and_redispatched() {
    let want = reference();
    // On 2 workers the run takes about half the in-process time, its first 40 % the
    // demonstrations: 30 % of the in-process time is well into the rollouts.
    let at = reference_run().1.mul_f64(0.3);
    let dir = TempDir::new("pool-stop");
    let mut stopped = None;
    // Both take shards even where one core is all there is (else the stopped one may be the
    // spare, holding nothing to redispatch).
    let (j, seen) = run_pool(
        &dir,
        "s",
        &["--workers", "2", "--oversubscribe"],
        &[("VFAUG_HANG_TIMEOUT_MS", "800")],
        |_, t, workers| {
            // Well into the rollouts: a hang in the short demos phase can outlive the phase
            // (the other worker meets its target), and the worker is then restarted at the
            // next phase's start with nothing left to redispatch.
            if stopped.is_none() && t > at && !workers.is_empty() {
                signal(workers[0], "STOP");
                stopped = Some(workers[0]);
            }
        },
    );
    let stopped = stopped.expect("a worker was stopped");
    assert_eq!(j["sha256"], want);
    assert!(j["redispatched"].as_u64().expect("n") >= 1, "{j}");
    assert!(!alive(stopped), "the hung worker was killed and reaped");
    assert_clean(&j, &seen);
}

/// A worker stopped for a moment and continued (SIGSTOP then SIGCONT: job control, a
/// debugger) carries on. It used to take the interrupted wait for its end, exit 0 and be
/// restarted: 69 such stops of both workers over the default job cost 2 restarts and 3
/// redispatched shards. A stop lands in the wait only when a worker is between shards, so the
/// test stops both workers every few tens of milliseconds for the whole run.
#[test]
fn worker_stopped_and_continued_carries_on_instead_of_exiting() {
    let want = reference();
    let dir = TempDir::new("pool-cont");
    let mut cycles = 0;
    // Six stops a poll, by kill(2) rather than a `kill` process each: stopped 10 ms, running
    // 5 ms, so a cycle takes about 8 ms of the run's own time (with the poll's 20 ms) and the
    // count follows the work, not the wall time. One 10 ms stop a poll gave only 18 cycles once
    // the run took 0.5 s.
    // A cycle counts when it stopped both workers.
    let (j, seen) = run_pool(&dir, "cont", &["--workers", "2"], &[], |_, _, workers| {
        if workers.len() < 2 {
            return;
        }
        for _ in 0..6 {
            let mut stopped = 0;
            for &w in workers {
                stopped += procs::send(w, Sig::Stop) as usize;
            }
            std::thread::sleep(Duration::from_millis(10));
            for &w in workers {
                procs::send(w, Sig::Cont);
            }
            std::thread::sleep(Duration::from_millis(5));
            cycles += (stopped == 2) as usize;
        }
    });
    eprintln!("{cycles} stop/continue cycles; summary {j}");
    assert!(cycles >= 20, "the run ended before the faults ({cycles})");
    assert_eq!(j["sha256"], want);
    assert_eq!(j["workers_started"], 2, "no worker exited: {j}");
    assert_eq!(j["redispatched"], 0, "{j}");
    assert_clean(&j, &seen);
}

#[test]
fn slow_consumer_loses_nothing() {
    if !vfaug_tests::has_test_hooks("slow_consumer_loses_nothing") {
        return;
    }
    let want = reference();
    let dir = TempDir::new("pool-slow");
    let (j, seen) = run_pool(
        &dir,
        "slow",
        &["--workers", "2"],
        &[("VFAUG_TEST_CONSUMER_DELAY_MS", "4")],
        |_, _, _| {},
    );
    assert_eq!(j["sha256"], want, "backpressure, not drops");
    assert_eq!(
        j["redispatched"], 0,
        "a slow consumer is not a dead worker: {j}"
    );
    assert_clean(&j, &seen);
}

/// A worker that sends malformed results (every 9th item's header carries a NaN) is never
/// trusted: each such message is counted and dropped, the sender restarted, its shards redone.
#[test]
fn malformed_results_are_rejected_counted_and_their_shards_redone() {
    if !vfaug_tests::has_test_hooks(
        "malformed_results_are_rejected_counted_and_their_shards_redone",
    ) {
        return;
    }
    let want = reference();
    let dir = TempDir::new("pool-corrupt");
    let (j, seen) = run_pool(
        &dir,
        "c",
        &["--workers", "2"],
        &[("VFAUG_TEST_CORRUPT_EVERY", "9")],
        |_, _, _| {},
    );
    assert_eq!(j["sha256"], want, "garbage never enters the dataset");
    assert!(j["rejected_messages"].as_u64().expect("n") >= 1, "{j}");
    assert!(j["redispatched"].as_u64().expect("n") >= 1, "{j}");
    assert_clean(&j, &seen);
}

#[test]
fn concurrent_runs_and_leftover_workers_do_not_interfere() {
    let pause = under_way_pause();
    let want = reference();
    let dir = TempDir::new("pool-iso");
    // A victim run: its workers are stopped, then its coordinator killed — stale processes
    // of an earlier run that stay around.
    let mut victim = generate_cmd(&dir, "victim", &["--workers", "2"])
        .spawn()
        .expect("spawn");
    let vpid = victim.id();
    let leftovers = wait_for_workers(vpid, 2);
    under_way(&dir.join("victim"), vpid, pause);
    for &p in &leftovers {
        signal(p, "STOP");
    }
    signal(vpid, "KILL");
    let _ = victim.wait();
    // Two runs at once, while the leftovers exist.
    let a = generate_cmd(&dir, "a", &["--workers", "2"])
        .spawn()
        .expect("a");
    let b = generate_cmd(&dir, "b", &["--workers", "2"])
        .spawn()
        .expect("b");
    let ((_, ja), (_, jb)) = (finish(a), finish(b));
    assert_eq!(ja["trajectories"], 120);
    assert_eq!(ja["sha256"], want);
    assert_eq!(jb["sha256"], want);
    assert_ne!(ja["run_prefix"], jb["run_prefix"]);
    assert!(!dir.join("victim/dataset.mcap").exists());
    // The victim's files were cleaned by the later runs (its coordinator is dead).
    let stale = run_files(&format!("vfaug_{vpid}_"));
    assert!(stale.is_empty(), "{stale:?}");
    // Resumed, the leftovers notice their coordinator is gone and exit.
    for &p in &leftovers {
        signal(p, "CONT");
    }
    let t = Instant::now();
    while leftovers.iter().any(|&p| alive(p)) && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        leftovers.iter().all(|&p| !alive(p)),
        "leftover workers still alive"
    );
    assert_clean(&ja, &[]);
    assert_clean(&jb, &[]);
}

#[test]
fn coordinator_sigkill_makes_workers_exit_and_leaves_no_final_file() {
    let pause = under_way_pause();
    let dir = TempDir::new("pool-coord-kill");
    let mut child = generate_cmd(&dir, "out", &["--workers", "2"])
        .spawn()
        .expect("spawn");
    let pid = child.id();
    let workers = wait_for_workers(pid, 2);
    assert_eq!(workers.len(), 2, "workers started");
    under_way(&dir.join("out"), pid, pause);
    signal(pid, "KILL");
    let _ = child.wait();
    let t = Instant::now();
    while workers.iter().any(|&p| alive(p)) && t.elapsed() < Duration::from_secs(8) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let exit_s = t.elapsed().as_secs_f64();
    assert!(
        workers.iter().all(|&p| !alive(p)),
        "workers still alive {exit_s:.1} s after the coordinator died"
    );
    eprintln!("workers exited {exit_s:.2} s after the coordinator's SIGKILL");
    assert!(
        !dir.join("out/dataset.mcap").exists(),
        "no file under the final name"
    );
}

#[test]
fn sigint_aborts_cleanly_without_a_half_file() {
    let pause = under_way_pause();
    let dir = TempDir::new("pool-sigint");
    let child = generate_cmd(&dir, "out", &["--workers", "2"])
        .spawn()
        .expect("spawn");
    let pid = child.id();
    let workers = wait_for_workers(pid, 2);
    under_way(&dir.join("out"), pid, pause);
    signal(pid, "INT");
    let out = child.wait_with_output().expect("wait");
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    assert!(stderr(&out).contains("interrupted"), "{}", stderr(&out));
    let left: Vec<_> = std::fs::read_dir(dir.join("out"))
        .map(|rd| rd.flatten().map(|e| e.file_name()).collect())
        .unwrap_or_default();
    assert!(
        left.is_empty(),
        "nothing left in the output directory: {left:?}"
    );
    for p in workers {
        assert!(!alive(p), "worker {p} outlived the interrupted run");
    }
    let stale = run_files(&format!("vfaug_{pid}_"));
    assert!(stale.is_empty(), "{stale:?}");
}

#[test]
fn missing_worker_binary_is_a_clear_error() {
    let dir = TempDir::new("pool-nobin");
    let out = generate_cmd(&dir, "out", &["--workers", "1"])
        .env("VFAUG_WORKER", "/nonexistent/vfaug-worker")
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("/nonexistent/vfaug-worker"),
        "{}",
        stderr(&out)
    );
    assert!(!dir.join("out").exists(), "no empty --out left behind");
}

/// Regression: a worker's kept episode used to decode as successful whatever happened, so the
/// on-policy rounds' `learner_succeeded` counted every episode on the pool (and the episode's
/// `success` in the file differed from the in-process run). A barely trained learner driving
/// alone (β = 0) fails most episodes: the pool must report the same failures as in-process, and
/// failed evaluation episodes (a lift the task cannot reach) must arrive as failed on both.
#[test]
fn failed_episodes_arrive_as_failed_in_process_and_on_the_pool() {
    let dir = TempDir::new("pool-failed");
    let cfg = dir.join("onpolicy.toml");
    std::fs::write(
        &cfg,
        "[dataset]\ndemos = 6\nrollouts = 12\nscene = false\n\
         [field]\nstrategy = \"on-policy\"\n\
         [field.on_policy]\nrounds = 1\nbeta = 0.0\nepochs = 1\n",
    )
    .expect("config");
    let run = |name: &str, extra: &[&str]| {
        let out = Command::new(bin("vfaug"))
            .args([
                "generate",
                "--config",
                cfg.to_str().expect("utf-8"),
                "--out",
            ])
            .arg(dir.join(name))
            .args(["--json", "-q"])
            .args(extra)
            .output()
            .expect("run vfaug");
        assert!(out.status.success(), "{}", stderr(&out));
        last_json(&out)
    };
    let a = run("in-process", &["--in-process"]);
    let b = run("pool", &["--workers", "2"]);
    let rounds = |j: &serde_json::Value| j["on_policy_rounds"].clone();
    let ok = a["on_policy_rounds"][0]["learner_succeeded"]
        .as_u64()
        .expect("learner_succeeded");
    let n = a["on_policy_rounds"][0]["episodes"]
        .as_u64()
        .expect("episodes");
    assert!(ok < n, "the test needs failed episodes: {ok}/{n} succeeded");
    assert_eq!(rounds(&a), rounds(&b), "pool vs in-process");
    assert_eq!(a["sha256"], b["sha256"]);

    let hard = dir.join("unreachable.toml");
    std::fs::write(&hard, "[task]\nsuccess_lift = 0.45\n").expect("config");
    let eval = |extra: &[&str]| {
        let out = Command::new(bin("vfaug"))
            .args([
                "eval",
                "--model",
                "field",
                "--perturb-steps",
                "0",
                "--triggers",
                "--episodes",
                "4",
            ])
            .args(["--config", hard.to_str().expect("utf-8"), "--json", "-q"])
            .args(extra)
            .output()
            .expect("run vfaug");
        assert!(out.status.success(), "{}", stderr(&out));
        last_json(&out)["steps"][0]["successes"].clone()
    };
    assert_eq!(eval(&["--in-process"]), serde_json::json!(0));
    assert_eq!(eval(&["--workers", "2"]), serde_json::json!(0));
}
