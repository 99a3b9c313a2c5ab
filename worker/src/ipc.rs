//! The pool's iceoryx2 services, defined once for the coordinator (which creates them) and the
//! workers (which open them).
//!
//! Per-run isolation: every run has its own `global.prefix`, which also names the /dev/shm files,
//! so two runs never meet and a stale process of an earlier run cannot reach this one. Per worker
//! slot and incarnation (a restart is a new incarnation) there is an order channel, a result
//! channel and a wake-up event; all workers share one event service that wakes the coordinator,
//! with the slot as event id (also the heartbeat).
//!
//! The defaults of iceoryx2 lose data (safe overflow overwrites the oldest sample); here overflow
//! is off and publishers retry until delivered, with a backpressure handler that gives up after a
//! deadline so a worker blocked on a dead coordinator does not hang forever.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use std::time::Duration;
use vfaug_protocol::wire::{OrderHeader, ResultHeader, STEP_BYTES};
use vfaug_protocol::{Config as VfaugConfig, layout::ACTION_DIM};

/// The iceoryx2 service type of the pool.
pub type Ipc = ipc::Service;
/// Order channel factory.
pub type OrdersService = publish_subscribe::PortFactory<Ipc, [u8], OrderHeader>;
/// Result channel factory.
pub type ResultsService = publish_subscribe::PortFactory<Ipc, [u8], ResultHeader>;
/// Order publisher (coordinator side).
pub type OrderPublisher = Publisher<Ipc, [u8], OrderHeader>;
/// Order subscriber (worker side).
pub type OrderSubscriber = Subscriber<Ipc, [u8], OrderHeader>;
/// Result publisher (worker side).
pub type ResultPublisher = Publisher<Ipc, [u8], ResultHeader>;
/// Result subscriber (coordinator side).
pub type ResultSubscriber = Subscriber<Ipc, [u8], ResultHeader>;

/// Errors of the pool's transport.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// An iceoryx2 call failed.
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx {
        /// What was being done.
        what: String,
        /// The error.
        detail: String,
    },
}

/// Wraps an iceoryx2 error with what was being done.
pub fn ice<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IpcError {
    let what = what.into();
    move |e| IpcError::Iceoryx {
        what,
        detail: format!("{e:?}"),
    }
}

/// Sizes shared by both sides.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoolSizes {
    /// Worker slots (event ids 1..=slots wake the coordinator).
    pub slots: usize,
    /// Items per shard.
    pub shard_size: usize,
    /// Longest episode in control steps.
    pub max_steps: usize,
    /// Orders a worker may have queued.
    pub order_buffer: usize,
    /// Results the coordinator may have queued from one worker before it blocks.
    pub result_buffer: usize,
}

impl PoolSizes {
    /// Sizes for a configuration.
    pub fn new(cfg: &VfaugConfig, slots: usize, shard_size: usize, result_buffer: usize) -> Self {
        let p = &cfg.planner;
        let max_steps = (cfg.task.horizon as usize)
            .max(cfg.field.max_steps as usize)
            .max((p.t_grasp + p.hold_steps) as usize + 1);
        Self {
            slots,
            shard_size,
            max_steps,
            order_buffer: 4,
            result_buffer,
        }
    }
    /// Largest order payload: a rollout shard carries up to `shard_size` reference demos.
    pub fn order_bytes(&self) -> usize {
        // Plus an on-policy learner's checkpoint path.
        self.shard_size * (48 + self.max_steps * STEP_BYTES)
            + 64
            + vfaug_protocol::wire::MAX_PATH_BYTES as usize
    }
    /// Largest result payload: one episode.
    pub fn result_bytes(&self) -> usize {
        self.max_steps * STEP_BYTES + 4 * ACTION_DIM
    }
    /// Shared memory one worker's services take, an upper estimate: iceoryx2 gives a
    /// publisher's data segment `buffer + borrowed (2) + loaned (2)` samples of the largest
    /// payload (`required_amount_of_samples_per_data_segment`), plus a header per sample and the
    /// segment's management; the events and connections add a few small files, each a page of
    /// tmpfs. Measured at the default sizes: data segments of 316,982 (orders) and 356,390
    /// (results) bytes and ~8 small files a worker, against 0.71 MiB estimated here.
    pub fn shm_bytes_per_worker(&self) -> u64 {
        let segment = |buffer: usize, payload: usize| {
            page_up((buffer + 2 + 2) * (payload + SAMPLE_OVERHEAD) + SEGMENT_OVERHEAD)
        };
        segment(self.order_buffer, self.order_bytes())
            + segment(self.result_buffer, self.result_bytes())
            + SMALL_FILES_PER_WORKER * PAGE
    }
    /// Shared memory of the coordinator's own services (its event, iceoryx2's management).
    pub fn shm_bytes_fixed(&self) -> u64 {
        COORDINATOR_PAGES * PAGE
    }
    /// Shared memory a pool of `slots` workers takes at most, with room for one restart in
    /// flight (a new incarnation's segments exist before the old ones are removed).
    pub fn shm_bytes(&self) -> u64 {
        self.shm_bytes_fixed() + (self.slots as u64 + 1) * self.shm_bytes_per_worker()
    }
}

/// tmpfs allocates whole pages.
const PAGE: u64 = 4096;
/// Per sample: iceoryx2's chunk header and alignment (measured ~200 bytes).
const SAMPLE_OVERHEAD: usize = 256;
/// Per data segment: the allocator's management (measured 1.3–4 KiB).
const SEGMENT_OVERHEAD: usize = 8192;
/// Connections, dynamic configurations and event management of one worker's services.
const SMALL_FILES_PER_WORKER: u64 = 12;
/// The coordinator's event and iceoryx2's global management.
const COORDINATOR_PAGES: u64 = 16;

fn page_up(bytes: usize) -> u64 {
    (bytes as u64).div_ceil(PAGE) * PAGE
}

/// The iceoryx2 configuration of a run: its own prefix.
pub fn run_config(prefix: &str) -> Result<Config, IpcError> {
    let mut c = Config::default();
    c.global.prefix = FileName::new(prefix.as_bytes()).map_err(ice("run prefix"))?;
    Ok(c)
}

/// Creates a node named `name` under the run's configuration. Signal handling stays with the
/// process (iceoryx2 would otherwise swallow SIGINT/SIGTERM).
pub fn node(cfg: &Config, name: &str) -> Result<Node<Ipc>, IpcError> {
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(ice("node name"))?)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(ice(format!("creating node {name}")))
}

fn service_name(s: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(s).map_err(ice(format!("service name {s}")))
}

/// Name prefix of a worker incarnation's services.
pub fn worker_tag(slot: usize, generation: u32) -> String {
    format!("vfaug/w{slot}.{generation}")
}

/// A one-publisher, one-subscriber slice channel that never overwrites (`create` on the
/// coordinator, else `open`).
fn channel<H: Default + std::fmt::Debug + ZeroCopySend>(
    node: &Node<Ipc>,
    name: &str,
    buffer: usize,
    create: bool,
) -> Result<publish_subscribe::PortFactory<Ipc, [u8], H>, IpcError> {
    let b = node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<[u8]>()
        .user_header::<H>()
        .enable_safe_overflow(false)
        .subscriber_max_buffer_size(buffer)
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .max_publishers(1)
        .max_subscribers(1)
        .max_nodes(4);
    if create {
        b.create().map_err(ice(format!("creating {name}")))
    } else {
        b.open().map_err(ice(format!("opening {name}")))
    }
}

/// The order channel of a worker incarnation.
pub fn orders_service(
    node: &Node<Ipc>,
    tag: &str,
    sizes: &PoolSizes,
    create: bool,
) -> Result<OrdersService, IpcError> {
    channel(node, &format!("{tag}/orders"), sizes.order_buffer, create)
}

/// The result channel of a worker incarnation.
pub fn results_service(
    node: &Node<Ipc>,
    tag: &str,
    sizes: &PoolSizes,
    create: bool,
) -> Result<ResultsService, IpcError> {
    channel(node, &format!("{tag}/results"), sizes.result_buffer, create)
}

/// The wake-up event of a worker incarnation (coordinator → worker).
pub fn wake_service(
    node: &Node<Ipc>,
    tag: &str,
    create: bool,
) -> Result<event::PortFactory<Ipc>, IpcError> {
    let b = node
        .service_builder(&service_name(&format!("{tag}/wake"))?)
        .event()
        .max_notifiers(1)
        .max_listeners(1)
        .max_nodes(4);
    if create {
        b.create().map_err(ice("creating the wake event"))
    } else {
        b.open().map_err(ice("opening the wake event"))
    }
}

/// The coordinator's wake-up event, shared by all workers (event id = slot + 1).
pub fn coordinator_service(
    node: &Node<Ipc>,
    sizes: &PoolSizes,
    create: bool,
) -> Result<event::PortFactory<Ipc>, IpcError> {
    let b = node
        .service_builder(&service_name("vfaug/coordinator")?)
        .event()
        // Killed workers keep their notifier until their node is cleaned up: leave room.
        .max_notifiers(4 * sizes.slots + 16)
        .max_listeners(1)
        .max_nodes(4 * sizes.slots + 16)
        .event_id_max_value(sizes.slots + 1);
    if create {
        b.create().map_err(ice("creating the coordinator event"))
    } else {
        b.open().map_err(ice("opening the coordinator event"))
    }
}

/// A publisher that never overwrites: static slices of `max_len` bytes, retry until delivered,
/// giving up after `give_up` (then `send` fails with `UnableToDeliver`).
pub fn publisher<H: Default + std::fmt::Debug + ZeroCopySend>(
    svc: &publish_subscribe::PortFactory<Ipc, [u8], H>,
    max_len: usize,
    give_up: Duration,
) -> Result<Publisher<Ipc, [u8], H>, IpcError> {
    svc.publisher_builder()
        .initial_max_slice_len(max_len)
        .allocation_strategy(AllocationStrategy::Static)
        .max_loaned_samples(2)
        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
        .set_backpressure_handler(move |info: &BackpressureInfo| {
            if info.elapsed_time > give_up {
                BackpressureAction::DiscardDataAndFail
            } else {
                BackpressureAction::Retry
            }
        })
        .create()
        .map_err(ice("creating a publisher"))
}

/// Where iceoryx2 puts a run's files: shared memory, and its root's service and node folders.
pub const RUN_DIRS: [&str; 4] = [
    "/dev/shm",
    "/tmp/iceoryx2",
    "/tmp/iceoryx2/services",
    "/tmp/iceoryx2/nodes",
];

/// iceoryx2's per-node folders (`nodes/<node id>/`): the node id is not prefixed, the files in
/// it are.
const NODE_DIRS: &str = "/tmp/iceoryx2/nodes";

/// Every file in [`RUN_DIRS`], and in the node folders under [`NODE_DIRS`], whose name satisfies
/// `keep`.
pub fn files_in_run_dirs(mut keep: impl FnMut(&str) -> bool) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let mut scan = |dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>| {
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                if e.file_type().is_ok_and(|t| !t.is_dir())
                    && keep(&e.file_name().to_string_lossy())
                {
                    out.push(e.path());
                }
            }
        }
    };
    for dir in RUN_DIRS {
        scan(std::path::Path::new(dir), &mut out);
    }
    for d in node_dirs() {
        scan(&d, &mut out);
    }
    out
}

/// iceoryx2 per-node folders that are empty and were last changed `age` ago or more: left when a
/// node's files were removed without its folder (1,358 folders had piled up here, 52 of them
/// empty). A young empty folder may be a node being created, so it stays.
pub fn empty_node_dirs(age: std::time::Duration) -> Vec<std::path::PathBuf> {
    node_dirs()
        .into_iter()
        .filter(|d| {
            let old = std::fs::metadata(d)
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_some_and(|e| e >= age);
            old && std::fs::read_dir(d).is_ok_and(|mut rd| rd.next().is_none())
        })
        .collect()
}

fn node_dirs() -> Vec<std::path::PathBuf> {
    std::fs::read_dir(NODE_DIRS)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .map(|e| e.path())
        .collect()
}

/// Removes the run's shared-memory segments that were never initialised: empty, and older than
/// `age`. A process killed or stopped between creating a segment and sizing it leaves one behind,
/// and iceoryx2 0.10's dead-node clean-up then waits for it to be sized for ever (its open loop
/// has no timeout when the mapping size is zero; `vfaug stress` hung on one for minutes). Removing
/// a segment that never got initialised is what iceoryx2 itself does with one it can open; a live
/// creator that was only paused loses its connection and is restarted like any failed worker.
/// Returns how many were removed.
pub fn remove_unsized_segments(prefix: &str, age: std::time::Duration) -> usize {
    let mut removed = 0;
    let Ok(rd) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    for e in rd.flatten() {
        if !e.file_name().to_string_lossy().starts_with(prefix) {
            continue;
        }
        let Ok(m) = e.metadata() else { continue };
        let old = m
            .modified()
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|d| d >= age);
        if m.is_file() && m.len() == 0 && old && std::fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Removes every file of a run prefix: the `global_mgmt` segment in /dev/shm stays behind
/// otherwise, and so do prefixed files under iceoryx2's root and the node folders of the run's
/// nodes (a SIGKILLed worker's stay behind: 1,358 of them had piled up here), which go too once
/// empty. Returns how many files were removed.
pub fn remove_run_files(prefix: &str) -> usize {
    let mut removed = 0;
    let mut parents = std::collections::BTreeSet::new();
    for f in files_in_run_dirs(|n| n.starts_with(prefix)) {
        if std::fs::remove_file(&f).is_ok() {
            removed += 1;
            parents.extend(f.parent().map(|p| p.to_path_buf()));
        }
    }
    for d in parents {
        if d.parent() == Some(std::path::Path::new(NODE_DIRS)) {
            // Fails, as it should, while another file is in it.
            let _ = std::fs::remove_dir(d);
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, SystemTime};

    /// The hang of `vfaug stress`: an empty segment left by a worker killed or stopped while
    /// creating it. Only the old empty one goes; a fresh empty one may be mid-creation, and a
    /// sized one is in use.
    #[test]
    fn unsized_segments_of_dead_creators_are_removed_and_nothing_else() {
        let prefix = format!("vfaug_test_{}_unsized_", std::process::id());
        let path = |n: &str| std::path::PathBuf::from(format!("/dev/shm/{prefix}{n}"));
        let old = SystemTime::now() - Duration::from_secs(10);
        let stale = std::fs::File::create(path("stale.connection")).expect("create");
        stale.set_modified(old).expect("set mtime");
        std::fs::File::create(path("fresh.connection")).expect("create");
        std::fs::write(path("sized.connection"), [0u8; 64]).expect("write");
        std::fs::File::options()
            .write(true)
            .open(path("sized.connection"))
            .and_then(|f| f.set_modified(old))
            .expect("set mtime");
        let other =
            std::path::PathBuf::from(format!("/dev/shm/vfaug_test_{}_other", std::process::id()));
        std::fs::File::create(&other)
            .and_then(|f| f.set_modified(old))
            .expect("create");

        assert_eq!(remove_unsized_segments(&prefix, Duration::from_secs(1)), 1);
        assert!(!path("stale.connection").exists());
        assert!(path("fresh.connection").exists());
        assert!(path("sized.connection").exists());
        assert!(other.exists(), "another prefix's file was touched");
        remove_run_files(&prefix);
        let _ = std::fs::remove_file(other);
    }
}
