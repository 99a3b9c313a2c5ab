//! Executors: who computes a job's items. The in-process executor runs them one after another in
//! this process; the pool (`crate::exec::pool`) shards them over worker processes. Both hand results
//! to the caller in canonical index order, so the output is the same bit for bit.

pub mod executor;
pub mod pool;

pub use executor::{ExecStats, Executor, InProcess, Target};
pub use pool::limits::{WORKER_RSS_BYTES, WORKERS_PER_CORE, check_workers, worker_bound};

use vfaug_protocol::Config;

/// Where a command's items run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Placement {
    /// Worker processes (default: the number of cores).
    pub workers: Option<usize>,
    /// In this process, without workers (the reference for determinism).
    pub in_process: bool,
    /// Every worker takes shards, even beyond the cores ([`pool::PoolOptions::active`]).
    pub oversubscribe: bool,
    /// Threads for camera images (default: one a worker; in-process, every core).
    pub render_threads: Option<usize>,
}

impl Placement {
    /// Refuses a worker count the machine cannot hold, or whose shared memory /dev/shm cannot,
    /// before anything is written. The resolve step calls it once a run, with the run's
    /// configuration (`merge`, whose configuration is the shards', once it has read them);
    /// [`Placement::executor`] and the pool trust it.
    pub fn check(&self, cfg: &Config) -> crate::Result<()> {
        if self.in_process {
            return Ok(());
        }
        let n = self.workers.unwrap_or_else(crate::util::cpu::cores);
        check_pool_workers(cfg, n)
    }

    /// The executor these options ask for: the pool (default: one worker per core), or
    /// in-process. The worker count was checked by [`Placement::check`].
    pub fn executor(&self, cfg: &Config) -> crate::Result<Box<dyn Executor>> {
        if self.in_process {
            let threads = self.render_threads.unwrap_or_else(crate::util::cpu::cores);
            return Ok(Box::new(InProcess::default().with_render_threads(threads)));
        }
        let n = self.workers.unwrap_or_else(crate::util::cpu::cores);
        let mut opts = crate::exec::pool::PoolOptions::new(n);
        if self.oversubscribe {
            opts.oversubscribe();
        }
        opts.render_threads = self.render_threads;
        Ok(Box::new(crate::exec::pool::Pool::start(cfg, opts)?))
    }
}

/// [`check_workers`] and [`pool::limits::check_shm`] for a pool of `n` workers with the default
/// options: the one check of a worker count, made once before a pool starts
/// ([`pool::Pool::start`] does not repeat it).
pub fn check_pool_workers(cfg: &Config, n: usize) -> crate::Result<()> {
    let o = crate::exec::pool::PoolOptions::new(n);
    check_workers(cfg, n, o.shard_size, o.result_buffer)?;
    pool::limits::check_shm(&vfaug_worker::ipc::PoolSizes::new(
        cfg,
        n,
        o.shard_size,
        o.result_buffer,
    ))
}
