//! Executors: who computes a job's items. The in-process executor runs them one after another in
//! this process; the pool (`crate::exec::pool`) shards them over worker processes. Both hand results
//! to the caller in canonical index order, so the output is the same bit for bit.

pub mod executor;
pub mod pool;

pub use executor::{ExecStats, Executor, InProcess, Target};

use vfaug_protocol::Config;

/// Where a command's items run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Placement {
    /// Worker processes (default: the number of cores).
    pub workers: Option<usize>,
    /// In this process, without workers (the reference for determinism).
    pub in_process: bool,
}

impl Placement {
    /// The executor these options ask for: the pool (default: one worker per core), or
    /// in-process.
    pub fn executor(&self, cfg: &Config) -> crate::Result<Box<dyn Executor>> {
        if self.in_process {
            return Ok(Box::new(InProcess));
        }
        let n = self
            .workers
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        crate::ensure!(n >= 1, "--workers must be at least 1");
        let pool = crate::exec::pool::Pool::start(cfg, crate::exec::pool::PoolOptions::new(n))?;
        Ok(Box::new(pool))
    }
}
