//! `vfaug stress`: the worker pool under a random fault schedule, checked against a fault-free
//! reference.
//!
//! A small dataset is first generated in-process (the reference). Then, until the duration is
//! over, rounds generate it again on a pool of many workers (default 8, on however few cores)
//! with one-item shards while a fault injector picks a random live worker every few tens of
//! milliseconds and SIGKILLs it, SIGSTOPs it for a moment and SIGCONTs it (shorter than the
//! hang timeout: the pool must ride it out), or SIGSTOPs it for good (a hang the pool must
//! detect, kill and redispatch), up to `--faults-per-round` faults, after which the round runs to
//! its end undisturbed (so it always ends). The rounds rotate between three kinds:
//!
//! * **faults** — the pool in this process, faults as above;
//! * **faults + slow consumer** — the same with a consumer that sleeps after every result, so
//!   the workers block on full buffers (backpressure) while being killed;
//! * **service restarts** — a `vfaug serve` daemon as a child process, the job submitted to it,
//!   the daemon SIGKILLed mid-job and restarted (up to three times: the resume path replays its
//!   committed units), worker faults injected into its pool meanwhile, and SIGTERM at the end.
//!
//! Each round checks: the dataset's SHA-256 equals the reference's; no worker process of the
//! round is left; no shared-memory file of the round is left; and the coordinator's resident
//! memory does not grow from round to round. The last line of `--json` is the summary with
//! `faults_injected`, `redispatched` and `verified` (true only if every round matched).

pub mod injector;

use crate::Context;
use crate::exec::pool::{Pool, PoolOptions};
use crate::generate::plan::Variant;
use crate::generate::variant::build_variant;
use injector::{Counts, Injector};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use vfaug_protocol::{Config, Domain, Rng};
use vfaug_worker::procs::{self, Sig};

/// Options of `vfaug stress`.
#[derive(Debug, Clone)]
pub struct StressOptions {
    /// How long to keep injecting (e.g. 60s, 5m, 1h); at least one round of each kind runs.
    pub duration: std::time::Duration,
    /// Worker processes (many on few cores is the point).
    pub workers: usize,
    /// Mean time between injected faults (ms).
    pub fault_interval_ms: u64,
    /// Faults injected in one round at most; then the round runs to its end undisturbed.
    pub faults_per_round: u64,
    /// The pool's hang timeout (ms): a worker silent this long is killed and its shards redone.
    pub hang_timeout_ms: u64,
    /// The dataset's configuration (`--config`, else [`stress_config`]: 4 demos, 24 rollouts,
    /// no scene topics), the run seed of the dataset and of the fault schedule, and whether
    /// only the summary is shown.
    pub run: crate::util::Run,
}

/// `vfaug stress`'s own configuration when no `--config` is given: 4 demos, 24 rollouts, no
/// scene topics (rounds that finish in seconds).
pub fn stress_config() -> crate::Result<Config> {
    Ok(Config::from_toml_str(
        STRESS_CONFIG,
        "<vfaug stress default>",
    )?)
}

/// The stress dataset unless `--config` is given: small, so a round takes seconds.
const STRESS_CONFIG: &str = "[dataset]\ndemos = 4\nrollouts = 24\nscene = false\n";

/// What one round saw.
#[derive(Debug)]
struct Round {
    kind: &'static str,
    /// SIGKILLs, SIGSTOP+SIGCONT pauses, SIGSTOP hangs.
    faults: [u64; 3],
    redispatched: u64,
    rejected: u64,
    restarts: u64,
    sha_ok: bool,
    leaked_processes: Vec<u32>,
    leaked_files: Vec<String>,
    rss_kb: u64,
    seconds: f64,
}

/// Workers and run files of `pids`' runs that outlived them (waiting a moment for exits).
fn leftovers(pids: &[u32], workers: &[u32]) -> (Vec<u32>, Vec<String>) {
    let t0 = Instant::now();
    while workers.iter().any(|&w| procs::alive(w)) && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let procs_left = workers
        .iter()
        .copied()
        .filter(|&w| procs::alive(w))
        .collect();
    let files = pids
        .iter()
        .flat_map(|pid| vfaug_worker::leaks::files_holding(&format!("vfaug_{pid}_")))
        .map(|p| p.display().to_string())
        .collect();
    (procs_left, files)
}

struct Ctx<'a> {
    cfg: &'a Config,
    seed: u64,
    reference: String,
    workers: usize,
    interval: Duration,
    hang_timeout: Duration,
    budget: u64,
    dir: PathBuf,
}

fn pool_round(ctx: &Ctx<'_>, round: u64, slow: bool) -> crate::Result<Round> {
    let t0 = Instant::now();
    let counts = Arc::new(Counts::default());
    let me = std::process::id();
    let seen = Arc::new(std::sync::Mutex::new(Vec::<u32>::new()));
    let mut opts = PoolOptions::new(ctx.workers);
    // Many workers on few cores is the point: every one takes shards, none stands by.
    opts.oversubscribe();
    opts.shard_size = 1;
    opts.hang_timeout = ctx.hang_timeout;
    opts.start_timeout = (ctx.hang_timeout * 3).max(Duration::from_secs(3));
    if slow {
        opts.consumer_delay = Some(Duration::from_millis(3));
        opts.result_buffer = 2;
    }
    let path = ctx.dir.join(format!("round-{round}.mcap"));
    let mut pool = Pool::start(ctx.cfg, opts)?;
    let prefix = crate::exec::Executor::run_prefix(&pool).unwrap_or_default();
    let seen2 = seen.clone();
    let parents: Arc<dyn Fn() -> Vec<u32> + Send + Sync> = Arc::new(move || {
        let now = procs::children_named(me, "vfaug-worker");
        if let Ok(mut s) = seen2.lock() {
            for p in &now {
                if !s.contains(p) {
                    s.push(*p);
                }
            }
        }
        vec![me]
    });
    let inj = Injector::start(
        parents,
        counts.clone(),
        ctx.interval,
        ctx.hang_timeout,
        ctx.seed ^ round,
        ctx.budget,
    );
    let g = build_variant(
        ctx.cfg,
        &mut pool,
        ctx.seed,
        Variant::WAug,
        &path,
        true,
        &mut crate::util::report::Discard,
    );
    inj.finish();
    drop(pool);
    let g = g?;
    let sha = crate::util::hash::sha256_file(&path)?;
    let _ = std::fs::remove_file(&path);
    let mut workers = seen.lock().map(|s| s.clone()).unwrap_or_default();
    workers.extend(procs::children_named(me, "vfaug-worker"));
    let (leaked_processes, mut leaked_files) = leftovers(&[], &workers);
    if !prefix.is_empty() {
        leaked_files.extend(
            vfaug_worker::leaks::files_holding(&prefix)
                .into_iter()
                .map(|p| p.display().to_string()),
        );
    }
    Ok(Round {
        kind: if slow {
            "faults+slow-consumer"
        } else {
            "faults"
        },
        faults: counts.get(),
        redispatched: g.exec.redispatched,
        rejected: g.exec.rejected_messages,
        restarts: 0,
        sha_ok: sha == ctx.reference,
        leaked_processes,
        leaked_files,
        rss_kb: procs::rss_kb(me).unwrap_or(0),
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The daemons' stderr, appended to one log per round (shown when a round fails).
fn daemon_log(state: &Path) -> PathBuf {
    state.with_extension("log")
}

fn log_tail(state: &Path) -> String {
    let text = std::fs::read_to_string(daemon_log(state)).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(15)..].join("\n")
}

fn spawn_daemon(ctx: &Ctx<'_>, state: &Path) -> crate::Result<std::process::Child> {
    let exe = std::env::current_exe()?;
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(daemon_log(state))
        .context("opening the daemon log")?;
    let child = std::process::Command::new(exe)
        .args(["serve", "--state-dir"])
        .arg(state)
        // All of them take shards, as in the other rounds.
        .args(["--workers", &ctx.workers.to_string(), "--oversubscribe"])
        .args(["--unit-items", "2"])
        .env(
            "VFAUG_HANG_TIMEOUT_MS",
            ctx.hang_timeout.as_millis().to_string(),
        )
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(log)
        .spawn()
        .context("starting vfaug serve")?;
    let t0 = Instant::now();
    while crate::serve::client::request(state, &json!({"op": "status"})).is_err() {
        crate::ensure!(
            t0.elapsed() < Duration::from_secs(30),
            "vfaug serve did not come up on {}",
            state.display()
        );
        std::thread::sleep(Duration::from_millis(30));
    }
    Ok(child)
}

fn service_round(ctx: &Ctx<'_>, round: u64) -> crate::Result<Round> {
    let t0 = Instant::now();
    let state = ctx.dir.join(format!("serve-{round}"));
    let counts = Arc::new(Counts::default());
    let daemon_pid = Arc::new(AtomicU64::new(0));
    let seen = Arc::new(std::sync::Mutex::new(Vec::<u32>::new()));
    let (dp, seen2) = (daemon_pid.clone(), seen.clone());
    let parents: Arc<dyn Fn() -> Vec<u32> + Send + Sync> = Arc::new(move || {
        let d = dp.load(Ordering::Relaxed) as u32;
        if d == 0 {
            return Vec::new();
        }
        if let Ok(mut s) = seen2.lock() {
            for p in procs::children_named(d, "vfaug-worker") {
                if !s.contains(&p) {
                    s.push(p);
                }
            }
        }
        vec![d]
    });
    let mut rng = Rng::for_item(ctx.seed ^ round, Domain::Eval, &[0x5e7e]);
    /// Kills a daemon still running when the round ends early (an error).
    struct Daemon(std::process::Child);
    impl Drop for Daemon {
        fn drop(&mut self) {
            if matches!(self.0.try_wait(), Ok(None)) {
                let _ = self.0.kill();
                let _ = self.0.wait();
            }
        }
    }
    let mut daemon = Daemon(spawn_daemon(ctx, &state)?);
    let mut daemons = vec![daemon.0.id()];
    daemon_pid.store(daemon.0.id() as u64, Ordering::Relaxed);
    let resp = crate::serve::client::request(
        &state,
        &json!({
            "op": "submit",
            "config_toml": ctx.cfg.to_toml_string(),
            "variant": "w-aug",
            "seed": ctx.seed,
            "source": "vfaug stress",
        }),
    )?;
    let job = resp["job"].as_str().context("no job id")?.to_string();
    // Half the pool rounds' rate: every daemon restart also restarts the whole pool.
    let inj = Injector::start(
        parents,
        counts.clone(),
        ctx.interval * 2,
        ctx.hang_timeout,
        ctx.seed ^ round,
        ctx.budget,
    );
    let mut restarts = 0u64;
    let mut next_kill_units = 1 + (rng.unit() * 3.0) as u64;
    let mut rss = 0;
    let result = loop {
        let st = match crate::serve::client::request(&state, &json!({"op": "status", "job": job})) {
            Ok(st) => st,
            Err(e) => {
                // A request can race the daemon's shutdown of a connection; a daemon that died
                // by itself is a failure.
                if let Ok(Some(status)) = daemon.0.try_wait() {
                    crate::bail!(
                        "vfaug serve exited by itself ({status}) during the stress job:\n{}",
                        log_tail(&state)
                    );
                }
                crate::ensure!(
                    t0.elapsed() < Duration::from_secs(600),
                    "status requests keep failing ({}):\n{}",
                    e.chain(),
                    log_tail(&state)
                );
                std::thread::sleep(Duration::from_millis(50));
                continue;
            }
        };
        let j = st["jobs"].get(0).cloned().unwrap_or_default();
        match j["state"].as_str() {
            Some("done") => break j,
            Some("failed") | Some("cancelled") => {
                crate::bail!("stress job {job}: {}", j)
            }
            _ => {}
        }
        crate::ensure!(
            t0.elapsed() < Duration::from_secs(600),
            "the stress job did not finish in 10 minutes: {j}\n{}",
            log_tail(&state)
        );
        let units = j["progress"]["units"].as_u64().unwrap_or(0);
        if restarts < 3 && units >= next_kill_units {
            rss = rss.max(procs::rss_kb(daemon.0.id()).unwrap_or(0));
            procs::send(daemon.0.id(), Sig::Kill);
            let _ = daemon.0.wait();
            restarts += 1;
            next_kill_units = units + 1 + (rng.unit() * 4.0) as u64;
            daemon = Daemon(spawn_daemon(ctx, &state)?);
            daemons.push(daemon.0.id());
            daemon_pid.store(daemon.0.id() as u64, Ordering::Relaxed);
        }
        std::thread::sleep(Duration::from_millis(25));
    };
    inj.finish();
    rss = rss.max(procs::rss_kb(daemon.0.id()).unwrap_or(0));
    procs::send(daemon.0.id(), Sig::Term);
    let exited = daemon.0.wait()?;
    crate::ensure!(
        exited.success(),
        "vfaug serve exited with {exited} on SIGTERM"
    );
    let sha_ok = result["sha256"].as_str() == Some(ctx.reference.as_str());
    let replayed = result["units_replayed"].as_u64().unwrap_or(0);
    let workers = seen.lock().map(|s| s.clone()).unwrap_or_default();
    let (leaked_processes, leaked_files) = leftovers(&daemons, &workers);
    let _ = std::fs::remove_dir_all(&state);
    let _ = std::fs::remove_file(daemon_log(&state));
    Ok(Round {
        kind: "service-restarts",
        faults: counts.get(),
        redispatched: 0,
        rejected: 0,
        restarts,
        // A restart that replayed nothing would mean the resume path was not exercised.
        sha_ok: sha_ok && (restarts == 0 || replayed > 0),
        leaked_processes,
        leaked_files,
        rss_kb: rss,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Rounds of faults for `args.duration`: pool rounds (worker SIGKILL/SIGSTOP/SIGCONT, slow
/// consumers) and service rounds (daemon restarts), every output checked against a fault-free
/// reference. The worker count was checked by the caller.
pub fn run_stress(
    args: &StressOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let (cfg, seed) = (&args.run.cfg, args.run.seed);
    // Dead nodes are the point here: iceoryx2's warnings about cleaning them up are noise.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let dir = std::env::temp_dir().join(format!("vfaug-stress-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let _cleanup = crate::util::output::RemoveDirOnDrop(dir.clone());
    let say = |s: String| {
        if !args.run.quiet {
            crate::note!("{s}");
        }
    };
    let t0 = Instant::now();
    let reference_path = dir.join("reference.mcap");
    let mut inproc = crate::exec::InProcess::default();
    let g = build_variant(
        cfg,
        &mut inproc,
        seed,
        Variant::WAug,
        &reference_path,
        true,
        &mut crate::util::report::Discard,
    )?;
    let reference = crate::util::hash::sha256_file(&reference_path)?;
    say(format!(
        "reference (in-process, fault-free): {} trajectories, {} transitions, sha256 {}… in {:.1} s",
        g.built.counts.episodes(),
        g.built.counts.transitions,
        &reference[..12],
        t0.elapsed().as_secs_f64()
    ));
    let ctx = Ctx {
        cfg,
        seed,
        reference: reference.clone(),
        workers: args.workers,
        interval: Duration::from_millis(args.fault_interval_ms),
        hang_timeout: Duration::from_millis(args.hang_timeout_ms),
        budget: args.faults_per_round,
        dir: dir.clone(),
    };
    let start = Instant::now();
    let mut rounds = Vec::new();
    let mut r = 0u64;
    // At least one round of each kind, then until the duration is over.
    while r < 3 || start.elapsed() < args.duration {
        let round = match r % 3 {
            0 => pool_round(&ctx, r, false)?,
            1 => pool_round(&ctx, r, true)?,
            _ => service_round(&ctx, r)?,
        };
        say(format!(
            "round {r:>3} {:<21} {:>4} faults, {:>3} redispatched, {:>2} rejected, {} restarts: \
             sha {}, {} leaked processes, {} leaked files, rss {} kB, {:.1} s",
            round.kind,
            round.faults.iter().sum::<u64>(),
            round.redispatched,
            round.rejected,
            round.restarts,
            if round.sha_ok { "ok" } else { "MISMATCH" },
            round.leaked_processes.len(),
            round.leaked_files.len(),
            round.rss_kb,
            round.seconds
        ));
        rounds.push(round);
        r += 1;
    }
    let by_kind = |k: usize| rounds.iter().map(|r| r.faults[k]).sum::<u64>();
    let faults = by_kind(0) + by_kind(1) + by_kind(2);
    let redispatched: u64 = rounds.iter().map(|r| r.redispatched).sum();
    let restarts: u64 = rounds.iter().map(|r| r.restarts).sum();
    let all_sha = rounds.iter().all(|r| r.sha_ok);
    let no_leaks = rounds
        .iter()
        .all(|r| r.leaked_processes.is_empty() && r.leaked_files.is_empty());
    // The in-process coordinator's memory after each pool round: bounded if the last pool
    // round is within 25 % + 16 MB of the first (a leak grows with every round).
    let pool_rss: Vec<u64> = rounds
        .iter()
        .filter(|r| r.kind != "service-restarts")
        .map(|r| r.rss_kb)
        .collect();
    let (first, last) = (
        pool_rss.first().copied().unwrap_or(0),
        pool_rss.last().copied().unwrap_or(0),
    );
    let memory_bounded = last as f64 <= first as f64 * 1.25 + 16_384.0;
    let verified = all_sha && no_leaks && memory_bounded;
    let secs = start.elapsed().as_secs_f64();
    rep.line(format!(
        "stress: {} rounds in {secs:.1} s; injected {faults} worker faults ({} SIGKILL, {} \
         SIGSTOP+SIGCONT pauses, {} SIGSTOP hangs) and {restarts} coordinator restarts; {redispatched} \
         shards redispatched",
        rounds.len(),
        by_kind(0),
        by_kind(1),
        by_kind(2),
    ));
    rep.line(format!(
        "verified: every output {} the fault-free reference; {}; coordinator memory {} kB → {} kB ({})",
        if all_sha { "matched" } else { "did NOT match" },
        if no_leaks {
            "no leaked processes or shared-memory files"
        } else {
            "LEAKS found"
        },
        first,
        last,
        if memory_bounded { "bounded" } else { "GROWING" }
    ));
    // What leaked, round by round, whatever `--quiet` says: a leak seen once in a CI run
    // of the suite could not be told apart afterwards (it printed only "LEAKS found").
    for (i, r) in rounds.iter().enumerate() {
        if !(r.leaked_processes.is_empty() && r.leaked_files.is_empty()) {
            rep.line(format!(
                "  round {i} ({}): leaked processes {:?}, leaked files {:?}",
                r.kind, r.leaked_processes, r.leaked_files
            ));
        }
    }
    rep.json(&json!({
        "faults_injected": faults,
        "sigkill": by_kind(0),
        "sigstop_sigcont": by_kind(1),
        "sigstop_hang": by_kind(2),
        "redispatched": redispatched,
        "coordinator_restarts": restarts,
        "rejected_messages": rounds.iter().map(|r| r.rejected).sum::<u64>(),
        "rounds": rounds.len(),
        "seconds": secs,
        "workers": args.workers,
        "reference_sha256": reference,
        "outputs_matched": all_sha,
        "no_leaks": no_leaks,
        "memory_bounded": memory_bounded,
        "rss_kb_first": first,
        "rss_kb_last": last,
        "verified": verified,
    }));
    crate::ensure!(verified, "stress: verification failed (see above)");
    Ok(())
}
