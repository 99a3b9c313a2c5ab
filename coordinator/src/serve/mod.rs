//! `vfaug serve`: a long-running generation service with a warm worker pool and a persistent
//! job queue on disk; `vfaug submit`, `status` and `cancel` talk to it.
//!
//! Control channel: a Unix socket `serve.sock` in the state directory (directory 0700, socket
//! 0600: only the user reaches it), one JSON request line and one JSON response line per
//! connection. Everything else is files, written by the daemon only, each atomically:
//!
//! ```text
//! STATE/serve.sock
//! STATE/jobs/<id>/job.json      id, variant, seed, config sha256 (written once, at submit)
//!                /config.toml   the normalised configuration
//!                /state.json    queued | running | done | failed | cancelled, result, error
//!                /units/P-START-END.vfe + .json   committed units (parts of phase P)
//!                /out/dataset.mcap, summary.json  the result
//! ```
//!
//! A job runs as the phases `generate` runs (`crate::generate::plan::phases`), each as a sequence of
//! *units*: item ranges of `--unit-items` items (an on-policy round is one unit, its learner
//! trained in the job directory) computed on the pool and committed (the `.vfe`
//! part, then its `.json` sidecar, whose presence marks the commit). The dataset is streamed
//! from the committed units in item order with `generate`'s stopping rule, the same walk `vfaug
//! merge` uses, so the output is the file `vfaug generate` writes with the same configuration.
//! After a crash or SIGKILL a restart replays the committed units and computes only the rest;
//! SIGTERM drains: the unit in flight is finished and committed, then the daemon exits 0.
//! Jobs run one after another, in submission order; the pool stays warm across jobs with the
//! same configuration (the workers load it at start) and is restarted for another one.

pub mod client;
mod control;
pub mod queue;

pub use queue::{JobSpec, JobState};
use queue::{commit_unit, find_unit, read_json, remove_stale_tmp, write_json};

use crate::Context;
use crate::dataset::mcap::{DatasetWriter, Provenance};
use crate::exec::Target;
use crate::generate::part::{Part, PhaseWalk};
use crate::generate::plan::{PhaseSpec, phases};
use crate::generate::summary::{Built, RunFacts};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::UnixListener;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use vfaug_protocol::Config;

/// Options of `vfaug serve`.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// The queue's directory (default: $XDG_STATE_HOME/vfaug, else ~/.local/state/vfaug).
    pub state_dir: Option<std::path::PathBuf>,
    /// Worker processes of the warm pool (default: the number of cores).
    pub workers: Option<usize>,
    /// Items per committed unit: what a crash can lose, and how often the daemon commits.
    pub unit_items: u64,
    /// Every worker takes shards, even beyond the cores (else one a core does, the rest stand
    /// by as spares).
    pub oversubscribe: bool,
    /// Threads that render camera images (default: one a worker).
    pub render_threads: Option<usize>,
    /// The owner's group may use the daemon too: state dir 0750 and socket 0660 (else 0700 and
    /// 0600, the owner only).
    pub group_access: bool,
}

/// The socket's file name in the state directory.
pub const SOCKET: &str = "serve.sock";
/// The lock file the running daemon holds (flock) for its lifetime.
pub const LOCK: &str = "serve.lock";

/// The state directory: `--state-dir`, else `$XDG_STATE_HOME/vfaug`, else
/// `~/.local/state/vfaug`.
pub fn state_dir(arg: Option<&Path>) -> crate::Result<PathBuf> {
    if let Some(p) = arg {
        return Ok(p.to_path_buf());
    }
    if let Some(x) = std::env::var_os("XDG_STATE_HOME").filter(|x| !x.is_empty()) {
        return Ok(PathBuf::from(x).join("vfaug"));
    }
    let home = std::env::var_os("HOME").context("neither --state-dir, XDG_STATE_HOME nor HOME")?;
    Ok(PathBuf::from(home).join(".local/state/vfaug"))
}

/// Live progress of the running job, for `status`.
#[derive(Debug, Clone, Default)]
struct Progress {
    job: Option<String>,
    phase: String,
    kept: u64,
    want: u64,
    items: u64,
    units: u64,
}

#[derive(Debug, Default)]
struct Shared {
    progress: Progress,
}

struct Daemon {
    dir: PathBuf,
    jobs: PathBuf,
    shared: Mutex<Shared>,
    stop: AtomicBool,
}

/// The warm pool and the configuration it was started for.
struct WarmPool {
    config_sha256: String,
    pool: crate::exec::pool::Pool,
}

/// How a job's run ended.
#[derive(Debug, Clone, Copy)]
enum RunEnd {
    Done,
    Cancelled,
    Drained,
}

/// A run stopped between two on-policy rounds (cancelled or drained), carried out of the round
/// walk as an error.
#[derive(Debug, thiserror::Error)]
#[error("the job was interrupted between two on-policy rounds")]
struct Interrupt(RunEnd);

impl Daemon {
    fn job_dir(&self, id: &str) -> PathBuf {
        self.jobs.join(id)
    }

    fn poll_stop(&self) -> bool {
        if crate::util::signal::requested() && !self.stop.swap(true, Ordering::SeqCst) {
            crate::note!("vfaug serve: termination requested, draining");
        }
        self.stop.load(Ordering::SeqCst)
    }

    /// Job ids in submission order.
    fn job_ids(&self) -> Vec<String> {
        let mut ids: Vec<String> = std::fs::read_dir(&self.jobs)
            .map(|rd| {
                rd.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with('j') && !n.contains('.'))
                    .collect()
            })
            .unwrap_or_default();
        ids.sort();
        ids
    }

    fn state(&self, id: &str) -> crate::Result<JobState> {
        read_json(&self.job_dir(id).join("state.json"))
    }

    fn set_state(&self, id: &str, st: &JobState) -> crate::Result<()> {
        write_json(&self.job_dir(id).join("state.json"), st)
    }

    /// The oldest job that is queued or was running when the daemon stopped.
    fn next_job(&self) -> Option<String> {
        let _g = self.shared.lock().ok()?;
        self.job_ids().into_iter().find(|id| {
            self.state(id)
                .map(|s| s.state == "queued" || s.state == "running")
                .unwrap_or(false)
        })
    }

    /// One unit of phase `phase` starting at item `start`: replayed if committed before;
    /// otherwise, unless the job is cancelled or the daemon drains (returned as the run's end),
    /// computed and committed.
    fn unit(
        &self,
        id: &str,
        units: &Path,
        phase: usize,
        start: u64,
        st: &mut JobState,
        compute: &mut dyn FnMut() -> crate::Result<Part>,
    ) -> crate::Result<Result<Part, RunEnd>> {
        if let Some(p) = find_unit(units, phase, start)? {
            st.units_replayed += 1;
            return Ok(Ok(p));
        }
        if self.cancelled(id) {
            return Ok(Err(RunEnd::Cancelled));
        }
        if self.poll_stop() {
            return Ok(Err(RunEnd::Drained));
        }
        let p = compute()?;
        commit_unit(units, phase, &p)?;
        st.units_computed += 1;
        Ok(Ok(p))
    }

    /// Publishes a running job's progress to `status`.
    fn publish(&self, id: &str, ph: &PhaseSpec, kept: u64, items: u64, st: &JobState) {
        if let Ok(mut sh) = self.shared.lock() {
            sh.progress = Progress {
                job: Some(id.to_string()),
                phase: ph.name().into(),
                kept,
                want: ph.want,
                items,
                units: st.units_computed + st.units_replayed,
            };
        }
    }

    fn cancelled(&self, id: &str) -> bool {
        self.job_dir(id).join("cancel").exists()
    }

    /// Runs (or resumes) job `id` to its end, a cancel, or a drain.
    fn run_job(
        &self,
        id: &str,
        pool: &mut Option<WarmPool>,
        pool_opts: &crate::exec::pool::PoolOptions,
        unit_items: u64,
    ) -> crate::Result<RunEnd> {
        let dir = self.job_dir(id);
        let spec: JobSpec = read_json(&dir.join("job.json"))?;
        let toml = std::fs::read_to_string(dir.join("config.toml"))
            .with_context(|| format!("reading {}", dir.join("config.toml").display()))?;
        let cfg = Config::from_toml_str(&toml, &dir.join("config.toml").display().to_string())?;
        let variant = crate::generate::plan::Variant::from_arg(&spec.variant)
            .with_context(|| format!("job {id}: unknown variant {}", spec.variant))?;
        if pool
            .as_ref()
            .is_none_or(|p| p.config_sha256 != spec.config_sha256)
        {
            // Another configuration: the workers load theirs at start, so start new ones.
            *pool = None;
            // The job's configuration sizes the pool's shared memory (cameras): checked here,
            // once a pool, as `--workers` was checked against the built-in one at start.
            crate::exec::check_pool_workers(&cfg, pool_opts.workers)?;
            *pool = Some(WarmPool {
                config_sha256: spec.config_sha256.clone(),
                pool: crate::exec::pool::Pool::start(&cfg, pool_opts.clone())?,
            });
        }
        let exec = &mut pool.as_mut().context("no pool")?.pool;
        let out_dir = dir.join("out");
        std::fs::create_dir_all(&out_dir)?;
        remove_stale_tmp(&out_dir);
        let data_path = out_dir.join("dataset.mcap");
        let units = dir.join("units");
        let mut st = JobState::new("running");
        self.set_state(id, &st)?;
        let mut w = DatasetWriter::create(
            &data_path,
            Provenance {
                seed: spec.seed,
                config_toml: toml.clone(),
            },
            &cfg,
        )?;
        w.use_executor(&*exec)?;
        let specs = phases(&cfg, variant);
        let mut walks: Vec<PhaseWalk> = Vec::new();
        let mut rounds = None;
        for (i, ph) in specs.iter().enumerate() {
            let demos = walks.last().map(|w| w.kept.clone()).unwrap_or_default();
            let kind = ph.kind(&demos);
            let mut walk = PhaseWalk::new(*ph, i + 1 < specs.len() || !ph.sliced());
            if !ph.sliced() {
                // On-policy rounds: a unit is a round, computed as `generate` computes it.
                let r = crate::generate::walk::walk_on_policy(
                    &cfg,
                    exec,
                    spec.seed,
                    &demos,
                    &mut walk,
                    &mut w,
                    &dir.join("learners"),
                    true,
                    &mut |start, round| {
                        let p = self
                            .unit(id, &units, i, start, &mut st, round)?
                            .map_err(|end| crate::Error::Source(Box::new(Interrupt(end))))?;
                        self.publish(id, ph, p.end, p.end, &st);
                        Ok(p)
                    },
                );
                match r {
                    Ok(log) => rounds = Some(log),
                    Err(e) => {
                        return match e.find::<Interrupt>() {
                            Some(Interrupt(end)) => Ok(*end),
                            None => Err(e),
                        };
                    }
                }
            }
            while !walk.done() {
                let start = walk.next_item();
                let end = (start + unit_items).min(ph.limit);
                let compute = &mut || {
                    let (p, _) = Part::compute(
                        &cfg,
                        exec,
                        spec.seed,
                        &kind,
                        Target::Range { start, end },
                        &mut |_| {},
                    )?;
                    Ok(p)
                };
                let part = match self.unit(id, &units, i, start, &mut st, compute)? {
                    Ok(p) => p,
                    Err(end) => return Ok(end),
                };
                walk.feed(&part, &kind, &mut w)?;
                self.publish(id, ph, walk.kept_count, walk.attempted, &st);
            }
            walk.finish()?;
            walks.push(walk);
        }
        let counts = w.finish()?;
        let summary = Built::of_walks(&cfg, variant, spec.seed, &walks, rounds, counts).summary(
            &data_path,
            RunFacts {
                job: Some(id.to_string()),
                ..RunFacts::default()
            },
        );
        summary.write(&out_dir.join("summary.json"))?;
        let sha = summary.sha256;
        st.state = "done".into();
        st.sha256 = Some(sha);
        st.dataset = Some(data_path.display().to_string());
        self.set_state(id, &st)?;
        // The units are not needed once the dataset is in place.
        let _ = std::fs::remove_dir_all(&units);
        Ok(RunEnd::Done)
    }
}

impl Daemon {
    fn finish_cancel(&self, id: &str) -> crate::Result<()> {
        let dir = self.job_dir(id);
        let _ = std::fs::remove_dir_all(dir.join("units"));
        remove_stale_tmp(&dir.join("out"));
        self.set_state(id, &JobState::new("cancelled"))?;
        crate::note!("vfaug serve: job {id} cancelled");
        Ok(())
    }
}

/// Sends `state` to systemd's notification socket (`$NOTIFY_SOCKET`, a path or an abstract
/// `@name`), if there is one; without it (not under systemd) nothing happens. A failure to
/// notify is not the daemon's failure: systemd times the start out on its own.
fn sd_notify(state: &str) {
    use std::os::unix::net::UnixDatagram;
    let Some(addr) = std::env::var_os("NOTIFY_SOCKET") else {
        return;
    };
    let Ok(sock) = UnixDatagram::unbound() else {
        return;
    };
    let addr = addr.to_string_lossy().into_owned();
    let _ = match addr.strip_prefix('@') {
        Some(name) => {
            use std::os::linux::net::SocketAddrExt;
            std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes())
                .and_then(|a| sock.send_to_addr(state.as_bytes(), &a))
        }
        None => sock.send_to(state.as_bytes(), &addr),
    };
}

/// The daemon's life: its state dir taken (locked, one daemon a dir), the socket answering,
/// jobs run in queue order on a warm pool of `workers` (checked by the caller), until SIGINT or
/// SIGTERM drains it.
pub fn run_daemon(args: &ServeOptions, workers: usize) -> crate::Result<()> {
    let dir = state_dir(args.state_dir.as_deref())?;
    std::fs::create_dir_all(dir.join("jobs"))
        .with_context(|| format!("creating {}", dir.display()))?;
    let (dir_mode, sock_mode) = if args.group_access {
        (0o750, 0o660)
    } else {
        (0o700, 0o600)
    };
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(dir_mode))
        .with_context(|| format!("restricting {} to mode {dir_mode:o}", dir.display()))?;
    // One daemon a state dir, for its whole life: an exclusive lock (released by the kernel
    // when the process ends, however it ends), taken before the socket is touched, so two
    // daemons starting at once cannot both pass a check and unlink each other's socket.
    let lock_path = dir.join(LOCK);
    let _lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .with_context(|| format!("opening {}", lock_path.display()))?;
    match _lock.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => crate::bail!(
            "a vfaug serve is already running on {} (it holds {})",
            dir.display(),
            lock_path.display()
        ),
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(e).with_context(|| format!("locking {}", lock_path.display()));
        }
    }
    let sock = dir.join(SOCKET);
    // We hold the lock: a socket file here is left from a daemon that was killed.
    let _ = std::fs::remove_file(&sock);
    let listener =
        UnixListener::bind(&sock).with_context(|| format!("listening on {}", sock.display()))?;
    std::fs::set_permissions(&sock, std::fs::Permissions::from_mode(sock_mode))?;
    listener.set_nonblocking(true)?;
    // SIGINT/SIGTERM from here on drain (the pool itself is started with signal handling off
    // and leaves the flag to us): the daemon polls it for its whole life.
    let _signals = crate::util::signal::Region::enter();

    let d = Arc::new(Daemon {
        jobs: dir.join("jobs"),
        dir: dir.clone(),
        shared: Mutex::new(Shared::default()),
        stop: AtomicBool::new(false),
    });
    let dl = d.clone();
    let listener_thread = std::thread::spawn(move || dl.listen(listener));
    let mut pool_opts = crate::exec::pool::PoolOptions::new(workers);
    pool_opts.handle_signals = false;
    pool_opts.render_threads = args.render_threads;
    if args.oversubscribe {
        pool_opts.oversubscribe();
    }
    crate::note!(
        "vfaug serve: {} (pid {}), {workers} workers ({} taking shards at once), units of {} \
         items",
        sock.display(),
        std::process::id(),
        pool_opts.active,
        args.unit_items
    );
    // The socket answers from here on: tell systemd (Type=notify), if it is watching.
    sd_notify("READY=1");
    let mut pool: Option<WarmPool> = None;
    let result = (|| -> crate::Result<()> {
        while !d.poll_stop() {
            let Some(id) = d.next_job() else {
                std::thread::sleep(Duration::from_millis(100));
                continue;
            };
            if d.cancelled(&id) {
                d.finish_cancel(&id)?;
                continue;
            }
            let t0 = Instant::now();
            crate::note!("vfaug serve: job {id} started");
            let end = d.run_job(&id, &mut pool, &pool_opts, args.unit_items);
            // The job's saved rollout starts are of no use to the next one: /dev/shm must not
            // fill up over a long-lived service.
            if let Some(p) = pool.as_ref() {
                p.pool.clear_starts();
            }
            match end {
                Ok(RunEnd::Done) => crate::note!(
                    "vfaug serve: job {id} done in {:.1} s",
                    t0.elapsed().as_secs_f64()
                ),
                Ok(RunEnd::Cancelled) => d.finish_cancel(&id)?,
                Ok(RunEnd::Drained) => {
                    crate::note!(
                        "vfaug serve: job {id} stopped at a committed unit; resumes on restart"
                    );
                }
                Err(e) if e.is_interrupted() => {
                    d.stop.store(true, Ordering::SeqCst);
                }
                Err(e) => {
                    crate::note!("vfaug serve: job {id} failed: {}", e.chain());
                    // A broken pool is not reused.
                    pool = None;
                    let mut st = JobState::new("failed");
                    st.error = Some(e.chain());
                    d.set_state(&id, &st)?;
                }
            }
            if let Ok(mut sh) = d.shared.lock() {
                sh.progress = Progress::default();
            }
        }
        Ok(())
    })();
    d.stop.store(true, Ordering::SeqCst);
    drop(pool);
    let _ = listener_thread.join();
    let _ = std::fs::remove_file(&sock);
    crate::note!("vfaug serve: stopped ({})", d.dir.display());
    result
}
