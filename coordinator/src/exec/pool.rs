//! The worker pool: worker processes fed over iceoryx2 shared memory.
//!
//! The coordinator spawns N `vfaug-worker` processes, each with its own order and result
//! channels under a per-run iceoryx2 prefix. Shards (a few consecutive items of a job) are
//! dispatched with at most `inflight` outstanding per worker and within a bounded window ahead of
//! the merge front, so memory depends on the work in flight, not on the dataset's size. A shard
//! is committed only when its DONE(n) arrives with all n items of the current attempt; committed
//! shards are merged strictly in shard order (the reorder buffer), which is what makes the result
//! identical to the in-process run for any worker count or fault schedule.
//!
//! Faults: a worker that exits or is killed (its child status, and iceoryx2 reports its node
//! dead) or that misses its heartbeat deadline (a hang, e.g. SIGSTOP), or that heartbeats but
//! returns nothing for its shards for ten hang timeouts (a lost order), is killed, reaped and
//! restarted as a new incarnation with fresh services; its outstanding shards are dispatched
//! again with a higher attempt number, and anything still arriving from an older attempt is
//! ignored. On SIGINT/SIGTERM the run stops with an error, workers are shut down and the run's
//! files removed; the caller drops its temporary output.
//!
//! Every message is validated before use (`wire::check_result_header`, `wire::decode_item`, then
//! its shard, attempt, sequence and item id). A message that fails is counted in
//! `rejected_messages` and dropped, and its sender is restarted like a dead worker: its shards go
//! out again, so a worker that sends garbage delays the run but never enters the dataset.

use crate::exec::{ExecStats, Executor, Target};
use iceoryx2::node::NodeView;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use vfaug_protocol::Config;
use vfaug_protocol::wire::{self, OrderHeader, WIRE_VERSION, WireError, order_kind, result_kind};
use vfaug_worker::eval::{EvalOutcome, Phase};
use vfaug_worker::ipc::{self, Ipc, PoolSizes};
use vfaug_worker::job::{EvalSpec, ItemResult, JobKind, RolloutInfo, item_id};

/// Pool tunables.
#[derive(Debug, Clone)]
pub struct PoolOptions {
    /// Worker processes.
    pub workers: usize,
    /// Items per shard.
    pub shard_size: usize,
    /// Shards outstanding per worker.
    pub inflight: usize,
    /// A worker silent this long (no heartbeat, no result) is treated as hung.
    pub hang_timeout: Duration,
    /// A new worker must say READY within this.
    pub start_timeout: Duration,
    /// Result buffer per worker (backpressure beyond it).
    pub result_buffer: usize,
    /// Test-only: sleep this long after each received result (a slow consumer).
    pub consumer_delay: Option<Duration>,
    /// SIGINT/SIGTERM abort a run with [`Interrupted`] (a command); off, the pool finishes its
    /// run and leaves the signal to the caller (`vfaug serve` drains).
    pub handle_signals: bool,
}

impl PoolOptions {
    /// Defaults for `workers` processes. Environment overrides (for tests):
    /// `VFAUG_TEST_CONSUMER_DELAY_MS` (a slow consumer), `VFAUG_HANG_TIMEOUT_MS`,
    /// `VFAUG_START_TIMEOUT_MS`.
    pub fn new(workers: usize) -> Self {
        let consumer_delay = std::env::var("VFAUG_TEST_CONSUMER_DELAY_MS")
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            .map(Duration::from_millis);
        Self {
            workers: workers.max(1),
            shard_size: 2,
            inflight: 2,
            hang_timeout: std::env::var("VFAUG_HANG_TIMEOUT_MS")
                .ok()
                .and_then(|v| v.parse::<u64>().ok())
                .map_or(Duration::from_secs(3), Duration::from_millis),
            start_timeout: std::env::var("VFAUG_START_TIMEOUT_MS")
                .ok()
                .and_then(|v| v.parse::<u64>().ok())
                .map_or(Duration::from_secs(20), Duration::from_millis),
            result_buffer: if consumer_delay.is_some() { 2 } else { 16 },
            consumer_delay,
            handle_signals: true,
        }
    }
}

struct Slot {
    generation: u32,
    child: Child,
    orders: ipc::OrderPublisher,
    results: ipc::ResultSubscriber,
    wake: iceoryx2::port::notifier::Notifier<Ipc>,
    _services: (
        ipc::OrdersService,
        ipc::ResultsService,
        iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    ),
    ready: bool,
    started: Instant,
    last_seen: Instant,
    /// (shard, attempt) dispatched to this incarnation and not yet committed.
    outstanding: Vec<(u64, u32)>,
    /// It sent a malformed message or an inconsistent shard: restart it.
    misbehaved: bool,
    /// Last dispatch to it or result from it: a worker that heartbeats but makes no progress
    /// on its shards for `10 × hang_timeout` is treated as hung too.
    last_progress: Instant,
}

/// The worker pool.
pub struct Pool {
    opts: PoolOptions,
    run_id: u64,
    prefix: String,
    config_path: PathBuf,
    config_hash: u64,
    sizes: PoolSizes,
    worker_bin: PathBuf,
    slots: Vec<Slot>,
    // Ports before their services before the node (fields drop in declaration order).
    coord: iceoryx2::port::listener::Listener<Ipc>,
    _coord_svc: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    node: Node<Ipc>,
    /// Shard numbers are unique over the pool's life: each job starts at this base.
    next_shard_base: u64,
    stats: ExecStats,
    /// Last: removes the run's files once everything above has been dropped.
    _files: RunFiles,
}

/// Removes a run's leftover files (the config copy, /dev/shm and iceoryx2 files) when dropped.
#[derive(Debug)]
struct RunFiles {
    prefix: String,
    config_path: PathBuf,
}

impl Drop for RunFiles {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.config_path);
        ipc::remove_run_files(&self.prefix);
    }
}

impl std::fmt::Debug for Pool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pool")
            .field("prefix", &self.prefix)
            .field("workers", &self.slots.len())
            .finish_non_exhaustive()
    }
}

/// The `vfaug-worker` binary: `VFAUG_WORKER`, else next to this executable.
pub fn worker_binary() -> anyhow::Result<PathBuf> {
    if let Some(p) = std::env::var_os("VFAUG_WORKER") {
        let p = PathBuf::from(p);
        anyhow::ensure!(
            p.is_file(),
            "the worker binary {} (from VFAUG_WORKER) is missing",
            p.display()
        );
        return Ok(p);
    }
    let exe = std::env::current_exe()?;
    let p = exe.with_file_name("vfaug-worker");
    anyhow::ensure!(
        p.exists(),
        "the worker binary {} is missing (build it with `cargo build --workspace --bins`, \
         set VFAUG_WORKER, or run with --in-process)",
        p.display()
    );
    Ok(p)
}

/// Removes the /dev/shm and iceoryx2 files of earlier runs whose coordinator is dead.
pub fn clean_stale_runs() -> usize {
    let mut prefixes = BTreeSet::new();
    ipc::files_in_run_dirs(|name| {
        // Prefixes are `vfaug_<coordinator pid>_<tag>_`.
        let mut parts = name.strip_prefix("vfaug_").unwrap_or("").splitn(3, '_');
        if let (Some(pid), Some(tag)) = (parts.next(), parts.next())
            && let Ok(pid) = pid.parse::<u32>()
            && !std::path::Path::new(&format!("/proc/{pid}")).exists()
        {
            prefixes.insert(format!("vfaug_{pid}_{tag}_"));
        }
        false
    });
    for p in &prefixes {
        ipc::remove_run_files(p);
    }
    prefixes.len()
}

fn random_tag() -> u64 {
    // Isolation only (never enters the data): time and pid are fine here.
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let mut x = t ^ ((std::process::id() as u64) << 32);
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^ (x >> 33)
}

impl Pool {
    /// Starts `opts.workers` workers for configuration `cfg`.
    pub fn start(cfg: &Config, opts: PoolOptions) -> anyhow::Result<Self> {
        let worker_bin = worker_binary()?;
        clean_stale_runs();
        let tag = random_tag();
        let prefix = format!("vfaug_{}_{:08x}_", std::process::id(), tag as u32);
        let run_id = tag | 1;
        let toml = cfg.to_toml_string();
        let config_path = std::env::temp_dir().join(format!("{prefix}config.toml"));
        std::fs::write(&config_path, &toml)?;
        let sizes = PoolSizes::new(cfg, opts.workers, opts.shard_size, opts.result_buffer);
        let ice_cfg = ipc::run_config(&prefix)?;
        let node = ipc::node(&ice_cfg, "coordinator")?;
        let coord_svc = ipc::coordinator_service(&node, &sizes, true)?;
        let coord = coord_svc
            .listener_builder()
            .create()
            .map_err(ipc::ice("coordinator listener"))?;
        let files = RunFiles {
            prefix: prefix.clone(),
            config_path: config_path.clone(),
        };
        let mut pool = Self {
            opts,
            run_id,
            prefix,
            config_path,
            config_hash: wire::config_hash(&toml),
            sizes,
            worker_bin,
            slots: Vec::new(),
            coord,
            _coord_svc: coord_svc,
            node,
            next_shard_base: 0,
            stats: ExecStats::default(),
            _files: files,
        };
        for i in 0..pool.opts.workers {
            let s = pool.spawn(i, 0)?;
            pool.slots.push(s);
        }
        pool.wait_ready()?;
        Ok(pool)
    }

    fn spawn(&mut self, slot: usize, generation: u32) -> anyhow::Result<Slot> {
        let tag = ipc::worker_tag(slot, generation);
        let orders_svc = ipc::orders_service(&self.node, &tag, &self.sizes, true)?;
        let results_svc = ipc::results_service(&self.node, &tag, &self.sizes, true)?;
        let wake_svc = ipc::wake_service(&self.node, &tag, true)?;
        let results = results_svc
            .subscriber_builder()
            .buffer_size(self.sizes.result_buffer)
            .create()
            .map_err(ipc::ice("result subscriber"))?;
        let orders = ipc::publisher(
            &orders_svc,
            self.sizes.order_bytes(),
            Duration::from_secs(5),
        )?;
        let wake = wake_svc
            .notifier_builder()
            .create()
            .map_err(ipc::ice("wake notifier"))?;
        let child = Command::new(&self.worker_bin)
            .args([
                "--run",
                &format!("{:x}", self.run_id),
                "--prefix",
                &self.prefix,
                "--slot",
                &slot.to_string(),
                "--generation",
                &generation.to_string(),
                "--config",
                &self.config_path.display().to_string(),
                "--parent",
                &std::process::id().to_string(),
                "--slots",
                &self.sizes.slots.to_string(),
                "--shard-size",
                &self.sizes.shard_size.to_string(),
                "--result-buffer",
                &self.sizes.result_buffer.to_string(),
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .map_err(|e| anyhow::anyhow!("starting {}: {e}", self.worker_bin.display()))?;
        self.stats.workers_started += 1;
        let now = Instant::now();
        Ok(Slot {
            generation,
            child,
            orders,
            results,
            wake,
            _services: (orders_svc, results_svc, wake_svc),
            ready: false,
            started: now,
            last_seen: now,
            outstanding: Vec::new(),
            misbehaved: false,
            last_progress: now,
        })
    }

    fn wait_ready(&mut self) -> anyhow::Result<()> {
        let mut restarts = 0;
        loop {
            let mut ignored = Vec::new();
            self.drain(&mut |_, _| ignored.push(()))?;
            // One ready worker is enough to start: the others join as they come up (a fault
            // during start-up must not hold the whole pool back).
            if self.slots.iter().any(|s| s.ready) {
                return Ok(());
            }
            // The run loop's health check: exited, dead node, or silent past the start timeout.
            for i in self.failed_slots() {
                let limit = restarts >= 8 * self.slots.len();
                if let Ok(Some(status)) = self.slots[i].child.try_wait() {
                    // Killed from outside (a fault, an OOM kill): start it again, a few times.
                    // Exiting by itself means a bad binary or configuration: say so.
                    use std::os::unix::process::ExitStatusExt;
                    anyhow::ensure!(
                        status.signal().is_some() && !limit,
                        "worker {i} exited during start-up ({status})"
                    );
                }
                anyhow::ensure!(
                    !limit,
                    "workers did not become ready within {:?}",
                    self.opts.start_timeout
                );
                restarts += 1;
                self.restart(i)?;
            }
            self.wait(Duration::from_millis(20))?;
        }
    }

    /// Waits for a worker's wake-up (or the timeout), recording heartbeats.
    fn wait(&mut self, timeout: Duration) -> anyhow::Result<()> {
        let mode = if self.opts.handle_signals {
            SignalHandlingMode::HandleTerminationRequests
        } else {
            SignalHandlingMode::Disabled
        };
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(mode)
            .create::<Ipc>()
            .map_err(ipc::ice("waitset"))?;
        let guard = waitset
            .attach_notification(&self.coord)
            .map_err(ipc::ice("attach"))?;
        let mut beats = Vec::new();
        let coord = &self.coord;
        let r = waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(&guard) {
                        let _ = coord.try_wait(|ev| beats.push(ev.id.as_value()));
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(ipc::ice("waitset wait"))?;
        drop(guard);
        let now = Instant::now();
        for b in beats {
            if let Some(s) = b.checked_sub(1).and_then(|i| self.slots.get_mut(i)) {
                s.last_seen = now;
            }
        }
        match r {
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt => {
                anyhow::bail!(Interrupted)
            }
            _ => Ok(()),
        }
    }

    /// Receives everything queued from all workers; READY is handled here, other messages are
    /// passed to `on` with the slot index.
    fn drain(&mut self, on: &mut dyn FnMut(usize, Received)) -> anyhow::Result<()> {
        let run_id = self.run_id;
        let max_steps = self.sizes.max_steps;
        for i in 0..self.slots.len() {
            loop {
                let slot = &mut self.slots[i];
                let sample = match slot.results.receive() {
                    Ok(Some(s)) => s,
                    Ok(None) => break,
                    Err(_) => break,
                };
                let h = *sample.user_header();
                if let Err(e) = wire::check_result_header(&h, run_id, max_steps) {
                    if let (WireError::Version { got }, result_kind::READY) = (&e, h.kind) {
                        anyhow::bail!(
                            "the worker binary speaks wire version {got}, this vfaug speaks \
                             {WIRE_VERSION}: rebuild both (cargo build --workspace --bins)"
                        );
                    }
                    // Never trusted: counted, dropped, and the sender restarted (its shards go
                    // out again), since a worker that sends garbage cannot be relied on.
                    self.stats.rejected_messages += 1;
                    slot.misbehaved = true;
                    continue;
                }
                slot.last_seen = Instant::now();
                if h.kind == result_kind::READY {
                    if h.index == slot.generation as u64 && !slot.ready {
                        let _ = slot.orders.update_connections();
                        send_order(slot, &go_header(run_id), &[], &[])?;
                        slot.ready = true;
                    }
                    continue;
                }
                let item = if h.kind == result_kind::ITEM {
                    match wire::decode_item(&h, sample.payload()) {
                        Ok((id, outcome)) => Some((id, outcome)),
                        Err(_) => {
                            self.stats.rejected_messages += 1;
                            self.slots[i].misbehaved = true;
                            continue;
                        }
                    }
                } else {
                    None
                };
                drop(sample);
                on(i, Received { h, item });
                if let Some(d) = self.opts.consumer_delay {
                    std::thread::sleep(d);
                }
            }
        }
        Ok(())
    }

    /// Kills and replaces slot `i`'s worker; returns the shards it had outstanding.
    fn restart(&mut self, i: usize) -> anyhow::Result<Vec<(u64, u32)>> {
        let generation = self.slots[i].generation + 1;
        {
            let s = &mut self.slots[i];
            let _ = s.child.kill();
            let _ = s.child.wait();
        }
        // Reclaim the dead incarnation's resources (its node is now dead).
        let _ = self.node.try_cleanup_dead_nodes();
        let fresh = self.spawn(i, generation)?;
        let old = std::mem::replace(&mut self.slots[i], fresh);
        Ok(old.outstanding)
    }

    /// Slots whose worker died (exited, or its node is dead) or hung.
    fn failed_slots(&mut self) -> Vec<usize> {
        let mut dead_nodes = BTreeSet::new();
        let cfg = self.node.config().clone();
        let _ = Node::<Ipc>::list(&cfg, |state| {
            if let NodeState::Dead(view) = &state
                && let Some(d) = view.details()
            {
                dead_nodes.insert(d.name().as_str().to_string());
            }
            CallbackProgression::Continue
        });
        let mut out = Vec::new();
        for (i, s) in self.slots.iter_mut().enumerate() {
            let exited = matches!(s.child.try_wait(), Ok(Some(_)));
            let dead = dead_nodes.contains(&format!("w{i}.{}", s.generation));
            let silent = if s.ready {
                s.last_seen.elapsed() > self.opts.hang_timeout
            } else {
                s.started.elapsed() > self.opts.start_timeout
            };
            let stuck = !s.outstanding.is_empty()
                && s.last_progress.elapsed() > self.opts.hang_timeout * 10;
            if exited || dead || silent || stuck || s.misbehaved {
                out.push(i);
            }
        }
        out
    }

    fn shutdown(&mut self) {
        for s in &mut self.slots {
            let h = OrderHeader {
                version: WIRE_VERSION,
                kind: order_kind::SHUTDOWN,
                run_id: self.run_id,
                ..Default::default()
            };
            let _ = send_order(s, &h, &[], &[]);
        }
        let t0 = Instant::now();
        for s in &mut self.slots {
            loop {
                // Keep draining so a worker blocked on a full result buffer can get to SHUTDOWN.
                while let Ok(Some(_)) = s.results.receive() {}
                match s.child.try_wait() {
                    Ok(Some(_)) => break,
                    _ if t0.elapsed() > Duration::from_secs(3) => {
                        let _ = s.child.kill();
                        let _ = s.child.wait();
                        break;
                    }
                    _ => std::thread::sleep(Duration::from_millis(5)),
                }
            }
        }
    }
}

/// The run was interrupted by SIGINT/SIGTERM.
#[derive(Debug, thiserror::Error)]
#[error("interrupted by a termination signal")]
pub struct Interrupted;

struct Received {
    h: wire::ResultHeader,
    item: Option<(
        vfaug_protocol::episodes::EpisodeId,
        Result<vfaug_protocol::episodes::Episode, vfaug_protocol::episodes::FailReason>,
    )>,
}

fn go_header(run_id: u64) -> OrderHeader {
    OrderHeader {
        version: WIRE_VERSION,
        kind: order_kind::GO,
        run_id,
        ..Default::default()
    }
}

fn send_order(
    slot: &mut Slot,
    h: &OrderHeader,
    refs: &[(u32, &vfaug_protocol::episodes::Episode)],
    tail: &[u8],
) -> anyhow::Result<bool> {
    let len = refs.iter().map(|(_, e)| wire::ref_len(e)).sum::<usize>() + tail.len();
    send_with(slot, h, len, |dst| {
        wire::write_refs_and(dst, refs, tail);
    })
}

fn send_bytes(slot: &mut Slot, h: &OrderHeader, bytes: &[u8]) -> anyhow::Result<bool> {
    send_with(slot, h, bytes.len(), |dst| {
        for (i, b) in dst.iter_mut().enumerate() {
            b.write(bytes.get(i).copied().unwrap_or(0));
        }
    })
}

/// Loans an order of `len` payload bytes, lets `fill` initialise every byte, sends it and wakes
/// the worker. Returns whether the worker's subscriber got it.
fn send_with(
    slot: &mut Slot,
    h: &OrderHeader,
    len: usize,
    fill: impl FnOnce(&mut [core::mem::MaybeUninit<u8>]),
) -> anyhow::Result<bool> {
    let mut s = slot
        .orders
        .loan_slice_uninit(len.max(1))
        .map_err(ipc::ice("loaning an order"))?;
    *s.user_header_mut() = *h;
    fill(s.payload_mut());
    // SAFETY: `fill` initialises every byte (both callers write the whole slice).
    let s = unsafe { s.assume_init() };
    let delivered = matches!(s.send(), Ok(1));
    let _ = slot.wake.notify();
    Ok(delivered)
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.shutdown();
        self.slots.clear();
        let _ = self.node.try_cleanup_dead_nodes();
        // The remaining fields drop next; `_files` removes what iceoryx2 leaves behind.
    }
}

struct JobState<'a> {
    kind: &'a JobKind,
    seed: u64,
    base: u64,
    /// Index of the job's first item (non-zero for a [`Target::Range`]).
    first_item: u64,
    n_items: u64,
    n_shards: u64,
    attempts: HashMap<u64, u32>,
    partial: HashMap<u64, Vec<ItemResult>>,
    committed: BTreeMap<u64, Vec<ItemResult>>,
    pending: BTreeSet<u64>,
    next_new: u64,
    merge_front: u64,
}

impl JobState<'_> {
    fn shard_range(&self, local: u64, shard_size: u64) -> (u64, u64) {
        let first = local * shard_size;
        (
            self.first_item + first,
            shard_size.min(self.n_items - first),
        )
    }
}

impl Executor for Pool {
    fn run(
        &mut self,
        cfg: &Config,
        seed: u64,
        kind: &JobKind,
        target: Target,
        sink: &mut dyn FnMut(ItemResult) -> anyhow::Result<()>,
    ) -> anyhow::Result<ExecStats> {
        anyhow::ensure!(
            wire::config_hash(&cfg.to_toml_string()) == self.config_hash,
            "the pool was started for another configuration"
        );
        let before = self.stats;
        let mut attempted = 0u64;
        let mut kept = 0u64;
        let s = self.opts.shard_size as u64;
        let n_items = match kind {
            JobKind::Rollouts { demos } | JobKind::OnPolicy { demos, .. } if demos.is_empty() => 0,
            _ => target.max_items(),
        };
        let n_shards = n_items.div_ceil(s);
        let mut st = JobState {
            kind,
            seed,
            base: self.next_shard_base,
            first_item: target.start(),
            n_items,
            n_shards,
            attempts: HashMap::new(),
            partial: HashMap::new(),
            committed: BTreeMap::new(),
            pending: BTreeSet::new(),
            next_new: 0,
            merge_front: 0,
        };
        self.next_shard_base += n_shards;
        let window = (self.slots.len() * self.opts.inflight * 2).max(4) as u64;
        while !target.met(attempted, kept) && st.merge_front < n_shards {
            // 1. Results.
            let mut got = Vec::new();
            self.drain(&mut |i, r| got.push((i, r)))?;
            for (i, r) in got {
                self.accept(&mut st, i, r);
            }
            // 2. Merge in shard order.
            while let Some(items) = st.committed.remove(&st.merge_front) {
                for r in items {
                    if target.met(attempted, kept) {
                        break;
                    }
                    attempted += 1;
                    kept += r.outcome.is_ok() as u64;
                    sink(r)?;
                }
                st.merge_front += 1;
            }
            if target.met(attempted, kept) || st.merge_front >= n_shards {
                break;
            }
            // 3. Health.
            for i in self.failed_slots() {
                for (shard, _) in self.restart(i)? {
                    if shard >= st.base && shard - st.base < n_shards {
                        let local = shard - st.base;
                        st.partial.remove(&local);
                        if !st.committed.contains_key(&local) {
                            st.pending.insert(local);
                            self.stats.redispatched += 1;
                        }
                    }
                }
            }
            // 4. Dispatch.
            self.dispatch(&mut st, window)?;
            // 5. Wait for news.
            self.wait(Duration::from_millis(50))?;
        }
        // Anything still outstanding belongs to a finished job: forget it.
        for slot in &mut self.slots {
            slot.outstanding
                .retain(|(shard, _)| *shard >= st.base + n_shards);
        }
        let mut out = self.stats;
        out.attempted = attempted;
        out.kept = kept;
        out.redispatched -= before.redispatched;
        out.rejected_messages -= before.rejected_messages;
        out.stale_messages -= before.stale_messages;
        Ok(out)
    }

    fn workers(&self) -> usize {
        self.slots.len()
    }

    fn run_prefix(&self) -> Option<String> {
        Some(self.prefix.clone())
    }
}

impl Pool {
    fn accept(&mut self, st: &mut JobState<'_>, slot: usize, r: Received) {
        let h = r.h;
        let s = self.opts.shard_size as u64;
        // Only the current attempt of a shard of this job, from the incarnation it went to.
        let local = match h.shard.checked_sub(st.base) {
            Some(l) if l < st.n_shards => l,
            _ => {
                self.stats.stale_messages += 1;
                return;
            }
        };
        let current = st.attempts.get(&local).copied();
        let owned = self.slots[slot]
            .outstanding
            .iter()
            .any(|&(sh, a)| sh == h.shard && a == h.attempt);
        if current != Some(h.attempt) || !owned || st.committed.contains_key(&local) {
            self.stats.stale_messages += 1;
            return;
        }
        self.slots[slot].last_progress = Instant::now();
        let (first, count) = st.shard_range(local, s);
        let part = st.partial.entry(local).or_default();
        match (h.kind, r.item) {
            (result_kind::ITEM, Some((id, outcome))) => {
                let expect = first + part.len() as u64;
                if h.index != expect
                    || h.seq as usize != part.len()
                    || id != item_id(st.kind, h.index)
                {
                    self.stats.rejected_messages += 1;
                    self.slots[slot].misbehaved = true;
                    return;
                }
                part.push(ItemResult {
                    index: h.index,
                    id,
                    outcome,
                    plan_ms: h.plan_us as f64 / 1e3,
                    rollout: matches!(st.kind, JobKind::Rollouts { .. } | JobKind::OnPolicy { .. })
                        .then_some(RolloutInfo {
                            uniform: h.uniform != 0,
                            distance: h.distance,
                        }),
                    eval: matches!(st.kind, JobKind::Eval { .. }).then_some(EvalOutcome {
                        success: h.status == 0,
                        perturbed: h.eval_flags & 2 != 0,
                        phase: Phase::from_u8((h.eval_phase_steps & 0xff) as u8),
                        steps: h.eval_phase_steps >> 8,
                        fired_at: (h.eval_fired_at != u32::MAX).then_some(h.eval_fired_at),
                    }),
                });
            }
            (result_kind::DONE, _) => {
                if h.index == count && part.len() as u64 == count {
                    let items = st.partial.remove(&local).unwrap_or_default();
                    st.committed.insert(local, items);
                    self.slots[slot]
                        .outstanding
                        .retain(|&(sh, a)| !(sh == h.shard && a == h.attempt));
                } else {
                    // A shard with items missing: it can never be committed as sent.
                    self.stats.rejected_messages += 1;
                    self.slots[slot].misbehaved = true;
                }
            }
            _ => {
                self.stats.rejected_messages += 1;
                self.slots[slot].misbehaved = true;
            }
        }
    }

    fn dispatch(&mut self, st: &mut JobState<'_>, window: u64) -> anyhow::Result<()> {
        let s = self.opts.shard_size as u64;
        for i in 0..self.slots.len() {
            while self.slots[i].ready && self.slots[i].outstanding.len() < self.opts.inflight {
                let local = if let Some(l) = st.pending.pop_first() {
                    l
                } else if st.next_new < st.n_shards && st.next_new < st.merge_front + window {
                    st.next_new += 1;
                    st.next_new - 1
                } else {
                    return Ok(());
                };
                let attempt = st.attempts.get(&local).map_or(0, |a| a + 1);
                st.attempts.insert(local, attempt);
                let (first, count) = st.shard_range(local, s);
                let mut h = OrderHeader {
                    version: WIRE_VERSION,
                    run_id: self.run_id,
                    shard: st.base + local,
                    attempt,
                    first_index: first,
                    count,
                    seed: st.seed,
                    config_hash: self.config_hash,
                    ..Default::default()
                };
                let mut refs = Vec::new();
                let mut path = Vec::new();
                let mut tail = Vec::new();
                match st.kind {
                    JobKind::Eval {
                        controller,
                        perturbation,
                    } => {
                        h.kind = order_kind::EVAL;
                        h.eval_step = perturbation.trigger.code();
                        h.eval_radius = perturbation.cube_distance.unwrap_or(-1.0);
                        h.eval_push = perturbation.push;
                        h.controller = match controller {
                            EvalSpec::Model(p) => {
                                path = p.display().to_string().into_bytes();
                                h.n_refs = path.len() as u32;
                                wire::controller::MODEL
                            }
                            EvalSpec::Scripted => wire::controller::SCRIPTED,
                            EvalSpec::Field => wire::controller::FIELD,
                        };
                    }
                    JobKind::Demos { random_start } => {
                        h.kind = order_kind::DEMOS;
                        h.random_start = *random_start as u32;
                    }
                    JobKind::Rollouts { demos } | JobKind::OnPolicy { demos, .. } => {
                        h.kind = order_kind::ROLLOUTS;
                        if let JobKind::OnPolicy { model, beta, .. } = st.kind {
                            tail = model.display().to_string().into_bytes();
                            h.model_len = tail.len() as u32;
                            h.beta = *beta;
                        }
                        let n = demos.len() as u64;
                        h.n_demos = n as u32;
                        let idx: BTreeSet<u64> = (first..first + count).map(|i| i % n).collect();
                        refs = idx
                            .into_iter()
                            .map(|j| (j as u32, &demos[j as usize]))
                            .collect();
                        h.n_refs = refs.len() as u32;
                    }
                }
                let slot = &mut self.slots[i];
                if slot.outstanding.is_empty() {
                    slot.last_progress = Instant::now();
                }
                slot.outstanding.push((h.shard, attempt));
                let sent = if path.is_empty() {
                    send_order(slot, &h, &refs, &tail)?
                } else {
                    send_bytes(slot, &h, &path)?
                };
                if !sent {
                    // Not delivered: the worker is gone; the health check restarts it and
                    // re-dispatches the shard.
                    break;
                }
            }
        }
        Ok(())
    }
}
