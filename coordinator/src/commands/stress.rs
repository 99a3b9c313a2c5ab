//! `vfaug stress`: the worker pool and the service under random faults, every output checked
//! against a fault-free reference.

pub use crate::faults::StressOptions;

/// The `vfaug stress` command: the worker count checked against the dataset's configuration
/// and the fault schedule's rates, then the rounds.
pub fn run(args: &StressOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    crate::exec::check_pool_workers(&args.run.cfg, args.workers)?;
    crate::ensure_usage!(
        args.fault_interval_ms >= 1,
        "--fault-interval-ms must be at least 1"
    );
    crate::ensure_usage!(
        args.faults_per_round >= 1,
        "--faults-per-round must be at least 1"
    );
    crate::faults::run_stress(args, rep)
}
