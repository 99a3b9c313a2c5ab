//! How many workers a machine can hold: a bound on `--workers` from the cores and the available
//! memory against a worker's measured footprint, and the shared memory the pool's segments take
//! against what /dev/shm has free, checked before anything starts. (A /dev/shm too small for the
//! segments did not fail: the coordinator died of SIGBUS when iceoryx2 first touched a page that
//! tmpfs could not back.)

use crate::util::output::{free_bytes, human};
use vfaug_protocol::Config;

/// Resident memory of one worker process, with margin: measured VmHWM 11.3–11.9 MB for pool
/// workers evaluating policies on this machine (a planner or field worker takes less).
pub const WORKER_RSS_BYTES: u64 = 16 << 20;
/// Workers per core at most: beyond the cores they only take turns (pool(4) on 2 cores ran at
/// 0.94 of pool(2)), and each one costs memory and a start-up.
pub const WORKERS_PER_CORE: usize = 8;

/// The most workers this machine can hold for `cfg`, and why: [`WORKERS_PER_CORE`] per core,
/// and what the available memory holds at [`WORKER_RSS_BYTES`] plus the pool's shared memory a
/// worker.
pub fn worker_bound(cfg: &Config, shard_size: usize, result_buffer: usize) -> (usize, String) {
    let cores = crate::util::cpu::cores();
    let by_cores = cores * WORKERS_PER_CORE;
    let shm =
        vfaug_worker::ipc::PoolSizes::new(cfg, 1, shard_size, result_buffer).shm_bytes_per_worker();
    let per = WORKER_RSS_BYTES + shm;
    let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
    match mem_available() {
        Some(avail) => {
            let by_mem = (avail / per).max(1) as usize;
            (
                by_cores.min(by_mem),
                format!(
                    "{WORKERS_PER_CORE} per core × {cores} cores = {by_cores}; available memory {:.0} MiB / {:.1} MiB a worker ({:.0} MiB resident + {:.1} MiB shared) = {by_mem}",
                    mib(avail),
                    mib(per),
                    mib(WORKER_RSS_BYTES),
                    mib(shm)
                ),
            )
        }
        None => (
            by_cores,
            format!("{WORKERS_PER_CORE} per core × {cores} cores = {by_cores}"),
        ),
    }
}

/// Refuses a worker count below 1 or above [`worker_bound`], naming the bound (a usage error);
/// `shard_size` and `result_buffer` are the pool's ([`super::PoolOptions`]).
pub fn check_workers(
    cfg: &Config,
    n: usize,
    shard_size: usize,
    result_buffer: usize,
) -> crate::Result<()> {
    if n < 1 {
        return Err(crate::Error::Usage("--workers must be at least 1".into()));
    }
    let (max, why) = worker_bound(cfg, shard_size, result_buffer);
    if n > max {
        return Err(crate::Error::Usage(format!(
            "--workers {n} is more than this machine can hold: at most {max} ({why})"
        )));
    }
    Ok(())
}

/// Where POSIX shared memory, and so every iceoryx2 segment, lives.
pub const SHM_DIR: &str = "/dev/shm";

/// Refuses a pool whose shared memory ([`vfaug_worker::ipc::PoolSizes::shm_bytes`]) does not fit
/// in what [`SHM_DIR`] has free, naming both sizes and the ways out.
pub fn check_shm(sizes: &vfaug_worker::ipc::PoolSizes) -> crate::Result<()> {
    let need = sizes.shm_bytes();
    let Some(free) = free_bytes(std::path::Path::new(SHM_DIR)) else {
        return Ok(());
    };
    if need > free {
        crate::bail!(
            "shared memory: {SHM_DIR} has {} free, a pool of {} workers needs up to {} ({} a \
             worker, {} for the coordinator, and one worker's more for a restart in flight); \
             free space in {SHM_DIR}, give the container a larger one (docker run --shm-size, a \
             Kubernetes emptyDir with medium: Memory), use fewer --workers, or run --in-process",
            human(free),
            sizes.slots,
            human(need),
            human(sizes.shm_bytes_per_worker()),
            human(sizes.shm_bytes_fixed())
        );
    }
    Ok(())
}

/// `MemAvailable` of /proc/meminfo, in bytes.
fn mem_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
