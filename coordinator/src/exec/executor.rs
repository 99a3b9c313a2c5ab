//! The executor interface: what a job runs until (its target), what running it took, and the
//! in-process executor, the reference every other executor must match bit for bit.

use vfaug_protocol::Config;
use vfaug_worker::CubeLiftEnv;
use vfaug_worker::job::{Cache, ItemResult, JobKind, run_item};

/// How many items to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// Items `0..n`, whatever their outcome.
    Attempts(u64),
    /// Items 0, 1, ... until `n` have been kept (succeeded), or `limit` attempted.
    Kept {
        /// Kept items wanted.
        n: u64,
        /// Attempts at most.
        limit: u64,
    },
    /// Items `start..end`, whatever their outcome: one slice of a job (a shard on another
    /// machine, or a unit the service commits), whose results depend on the item ids alone.
    Range {
        /// First item.
        start: u64,
        /// One past the last item.
        end: u64,
    },
}

impl Target {
    /// The largest number of items this target can need.
    pub fn max_items(&self) -> u64 {
        match *self {
            Target::Attempts(n) => n,
            Target::Kept { limit, .. } => limit,
            Target::Range { start, end } => end.saturating_sub(start),
        }
    }

    /// The first item's index (0 but for a range).
    pub fn start(&self) -> u64 {
        match *self {
            Target::Range { start, .. } => start,
            _ => 0,
        }
    }

    /// Whether the `attempted` items run so far (from [`Target::start`]), `kept` of them kept,
    /// already meet the target.
    pub fn met(&self, attempted: u64, kept: u64) -> bool {
        match *self {
            Target::Attempts(n) => attempted >= n,
            Target::Kept { n, limit } => kept >= n || attempted >= limit,
            Target::Range { .. } => attempted >= self.max_items(),
        }
    }
}

/// What running a job took.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ExecStats {
    /// Items handed to the caller.
    pub attempted: u64,
    /// Of those, kept.
    pub kept: u64,
    /// Shards dispatched again after a worker died or hung.
    pub redispatched: u64,
    /// Worker processes started in all (restarts included); 0 in-process.
    pub workers_started: u64,
    /// Messages rejected by validation (malformed, another run or wire version).
    pub rejected_messages: u64,
    /// Valid messages ignored as stale (a superseded attempt, a job already finished).
    pub stale_messages: u64,
    /// Wall time inside the executor's runs, µs.
    pub run_us: u64,
    /// Active workers' time without a shard during those runs, µs: the integral of the active
    /// workers not holding one (spares standing by are not counted), what the pool loses to
    /// dispatch latency and a job's start and tail (0 in-process).
    pub worker_idle_us: u64,
}

impl ExecStats {
    /// Adds `b`'s counters (workers started: the larger of the two).
    pub fn add(&mut self, b: &ExecStats) {
        self.attempted += b.attempted;
        self.kept += b.kept;
        self.redispatched += b.redispatched;
        self.workers_started = self.workers_started.max(b.workers_started);
        self.rejected_messages += b.rejected_messages;
        self.stale_messages += b.stale_messages;
        self.run_us += b.run_us;
        self.worker_idle_us += b.worker_idle_us;
    }
}

/// Something that runs jobs.
pub trait Executor {
    /// Runs items of `kind` in canonical order until `target` is met, passing each result to
    /// `sink` in index order.
    fn run(
        &mut self,
        cfg: &Config,
        seed: u64,
        kind: &JobKind,
        target: Target,
        sink: &mut dyn FnMut(ItemResult) -> crate::Result<()>,
    ) -> crate::Result<ExecStats>;

    /// Number of worker processes (0 in-process).
    fn workers(&self) -> usize;

    /// Of them, the workers given shards at once; the rest stand by as spares.
    fn active_workers(&self) -> usize {
        self.workers()
    }

    /// The iceoryx2 prefix of the run's shared-memory files, if there are any.
    fn run_prefix(&self) -> Option<String> {
        None
    }

    /// Threads the coordinator renders a dataset's camera images on (the file is the same for
    /// any count): by default one a worker.
    fn render_threads(&self) -> usize {
        self.workers().max(1)
    }

    /// Whether a dataset written from this executor's results is written on a thread of its
    /// own (the file is the same either way): by default where there are workers, so the
    /// coordinator's loop only merges and encodes. In-process writes inline, on its one thread:
    /// the one-core reference the pool's scaling is measured against.
    fn writer_thread(&self) -> bool {
        self.workers() > 0
    }
}

/// Runs items in this process, one after another. It keeps the demonstrations' states at
/// rollout starts from one job to the next (the demonstration job saves them, the rollout job
/// restores them: `vfaug_worker::starts`).
#[derive(Debug, Default)]
pub struct InProcess {
    starts: vfaug_worker::starts::Starts,
    /// Threads for camera images (0: one, the one-core reference the benchmarks measure).
    render_threads: usize,
}

impl InProcess {
    /// This executor, with camera images rendered on `n` threads.
    pub fn with_render_threads(mut self, n: usize) -> Self {
        self.render_threads = n;
        self
    }

    /// An executor that replays every rollout start (the reference of `vfaug bench generate`).
    pub fn replaying() -> Self {
        Self {
            starts: vfaug_worker::starts::Starts::none(),
            render_threads: 0,
        }
    }
}

impl Executor for InProcess {
    fn run(
        &mut self,
        cfg: &Config,
        seed: u64,
        kind: &JobKind,
        target: Target,
        sink: &mut dyn FnMut(ItemResult) -> crate::Result<()>,
    ) -> crate::Result<ExecStats> {
        // Items are polled for a signal one by one: it stops the run cleanly (exit 130).
        let _signals = crate::util::signal::Region::enter();
        let t0 = std::time::Instant::now();
        let mut env = CubeLiftEnv::new(&cfg.task).without_penetration_query();
        let mut stats = ExecStats::default();
        if let JobKind::Rollouts { demos } | JobKind::OnPolicy { demos, .. } = kind
            && demos.is_empty()
        {
            return Ok(stats);
        }
        let mut cache = Cache::with_starts(std::mem::take(&mut self.starts));
        let mut run = || {
            while !target.met(stats.attempted, stats.kept) {
                crate::util::signal::check()?;
                let index = target.start() + stats.attempted;
                let r = run_item(cfg, &mut env, &mut cache, seed, kind, index)?;
                stats.attempted += 1;
                stats.kept += r.outcome.is_ok() as u64;
                sink(r)?;
            }
            crate::Result::Ok(())
        };
        let done = run();
        self.starts = std::mem::take(&mut cache.starts);
        stats.run_us = t0.elapsed().as_micros() as u64;
        done.map(|()| stats)
    }

    fn workers(&self) -> usize {
        0
    }

    fn render_threads(&self) -> usize {
        self.render_threads.max(1)
    }
}
