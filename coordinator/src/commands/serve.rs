//! `vfaug serve`: the generation service (a warm worker pool and a persistent job queue).

pub use crate::serve::ServeOptions;

/// The `vfaug serve` command: its settings checked (the worker count against the built-in
/// configuration; each job's own is checked when its pool starts), then the daemon.
pub fn run(args: &ServeOptions) -> crate::Result<()> {
    let workers = args.workers.unwrap_or_else(crate::util::cpu::cores);
    crate::exec::check_pool_workers(&vfaug_protocol::Config::default(), workers)?;
    crate::ensure_usage!(args.unit_items >= 1, "--unit-items must be at least 1");
    crate::serve::run_daemon(args, workers)
}
