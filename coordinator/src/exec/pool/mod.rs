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
//! ignored. A worker that fails by itself (a non-zero exit code, not a signal) three times in a
//! row without finishing a shard stops the run with an error instead: it would fail the same way
//! forever (a checkpoint it cannot read, a worker of another build). On SIGINT/SIGTERM the run
//! stops with an error, workers are shut down and the run's files removed; the caller drops its
//! temporary output.
//!
//! Every message is validated before use (`wire::check_result_header`, `wire::decode_item`, then
//! its shard, attempt, sequence and item id). A message that fails is counted in
//! `rejected_messages` and dropped, and its sender is restarted like a dead worker: its shards go
//! out again, so a worker that sends garbage delays the run but never enters the dataset.

use crate::exec::executor::ExecStats;
use iceoryx2::node::NodeView;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use vfaug_protocol::Config;
use vfaug_protocol::wire::{self, OrderHeader, WIRE_VERSION, WireError, order_kind, result_kind};
use vfaug_worker::ipc::{self, Ipc, PoolSizes};

/// Pool tunables.
#[derive(Debug, Clone)]
pub struct PoolOptions {
    /// Worker processes.
    pub workers: usize,
    /// Items per shard.
    pub shard_size: usize,
    /// Shards outstanding per worker.
    pub inflight: usize,
    /// Workers given shards at once; the others stand by as spares and take the place of one
    /// that dies, hangs or is being restarted. Default: every worker, at most the cores this
    /// process may use (`util::cpu::cores`: the CPU affinity and a cgroup's quota, rounded
    /// up): more workers than cores only time-share them, and measured 0.95–1.02× the
    /// pool's rate at one worker a core (docs/generation-speed.md, "2026-12-21: more workers than cores").
    pub active: usize,
    /// Threads for camera images in the coordinator (default: one a worker).
    pub render_threads: Option<usize>,
    /// A worker silent this long (no heartbeat, no result) is treated as hung.
    pub hang_timeout: Duration,
    /// A new worker must say READY within this.
    pub start_timeout: Duration,
    /// Result buffer per worker (backpressure beyond it).
    pub result_buffer: usize,
    /// Test-only: sleep this long after each received result (a slow consumer).
    pub consumer_delay: Option<Duration>,
    /// SIGINT/SIGTERM abort a run with [`crate::Error::Interrupted`] (a command); off, the pool finishes its
    /// run and leaves the signal to the caller (`vfaug serve` drains).
    pub handle_signals: bool,
    /// Workers replay every rollout start instead of restoring saved ones (the reference
    /// `vfaug bench generate` measures against; the same data).
    pub replay_starts: bool,
}

/// The slow-consumer hook `VFAUG_TEST_CONSUMER_DELAY_MS`, in a test build (debug assertions
/// on) only: a release binary reads no `VFAUG_TEST_*` variable.
#[cfg(debug_assertions)]
fn test_consumer_delay() -> Option<Duration> {
    std::env::var("VFAUG_TEST_CONSUMER_DELAY_MS")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .map(Duration::from_millis)
}

#[cfg(not(debug_assertions))]
fn test_consumer_delay() -> Option<Duration> {
    None
}

impl PoolOptions {
    /// Defaults for `workers` processes. Environment overrides: `VFAUG_TEST_CONSUMER_DELAY_MS`
    /// (a slow consumer; test builds only), `VFAUG_HANG_TIMEOUT_MS`,
    /// `VFAUG_START_TIMEOUT_MS`.
    pub fn new(workers: usize) -> Self {
        let consumer_delay = test_consumer_delay();
        let workers = workers.max(1);
        Self {
            workers,
            shard_size: 2,
            inflight: 2,
            active: workers.min(crate::util::cpu::cores()),
            render_threads: None,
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
            replay_starts: false,
        }
    }

    /// Every worker takes shards (`--oversubscribe`): more workers than cores time-share them
    /// instead of standing by as spares.
    pub fn oversubscribe(&mut self) {
        self.active = self.workers;
    }
}

/// The worker pool.
pub struct Pool {
    opts: PoolOptions,
    run_id: u64,
    prefix: String,
    /// The configuration every worker gets on its stdin.
    config_toml: String,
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
    /// When iceoryx2's node list was last read, and the dead nodes it held.
    dead_scan: Option<(Instant, BTreeSet<String>)>,
    /// When the run loop last checked the workers' health (see [`HEALTH_EVERY`]).
    health_at: Option<Instant>,
    /// Last: removes the run's files once everything above has been dropped.
    _files: RunFiles,
    /// SIGINT/SIGTERM only set the flag while the pool lives: it polls it ([`crate::util::signal`]).
    _signals: crate::util::signal::Region,
}

/// Removes a run's leftover files (/dev/shm and iceoryx2 files) when dropped.
#[derive(Debug)]
struct RunFiles {
    prefix: String,
}

impl Drop for RunFiles {
    fn drop(&mut self) {
        ipc::remove_run_files(&self.prefix);
    }
}

impl std::fmt::Debug for Pool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pool")
            .field("prefix", &self.prefix)
            .field("workers", &self.slots.len())
            .field("active", &self.active())
            .finish_non_exhaustive()
    }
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
    /// Starts `opts.workers` workers for configuration `cfg`. The count was checked by the
    /// caller, once ([`crate::exec::check_pool_workers`]).
    pub fn start(cfg: &Config, opts: PoolOptions) -> crate::Result<Self> {
        let signals = crate::util::signal::Region::enter();
        let worker_bin = worker_binary()?;
        clean_stale_runs();
        let tag = random_tag();
        let prefix = format!("vfaug_{}_{:08x}_", std::process::id(), tag as u32);
        let run_id = tag | 1;
        let toml = cfg.to_toml_string();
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
        };
        let mut pool = Self {
            opts,
            run_id,
            prefix,
            config_hash: wire::config_hash(&toml),
            config_toml: toml,
            sizes,
            worker_bin,
            slots: Vec::new(),
            coord,
            _coord_svc: coord_svc,
            node,
            next_shard_base: 0,
            stats: ExecStats::default(),
            dead_scan: None,
            health_at: None,
            _files: files,
            _signals: signals,
        };
        for i in 0..pool.opts.workers {
            // A signal during start-up stops it here (the pool's drop takes the started ones).
            pool.check_signal()?;
            let s = pool.spawn(i, 0)?;
            pool.slots.push(s);
        }
        pool.wait_ready(false)?;
        Ok(pool)
    }

    /// Starts the worker of `slot`, incarnation `generation` ([`slot::Launch::spawn`]).
    fn spawn(&mut self, slot: usize, generation: u32) -> crate::Result<Slot> {
        let s = slot::Launch {
            node: &self.node,
            sizes: &self.sizes,
            worker_bin: &self.worker_bin,
            replay_starts: self.opts.replay_starts,
            run_id: self.run_id,
            prefix: &self.prefix,
            config_toml: &self.config_toml,
        }
        .spawn(slot, generation)?;
        self.stats.workers_started += 1;
        Ok(s)
    }

    /// Removes the rollout starts the workers saved so far (`vfaug_worker::starts`): between
    /// the jobs of a long-lived pool.
    pub fn clear_starts(&self) {
        vfaug_worker::starts::remove_shared(&self.prefix);
    }

    /// Workers given shards at once ([`PoolOptions::active`]), at least one and at most all.
    pub fn active(&self) -> usize {
        self.opts.active.clamp(1, self.slots.len().max(1))
    }

    /// Waits until every worker is ready: a benchmark of the pool's throughput starts its clock
    /// here, not while the last workers are still coming up.
    pub fn wait_all_ready(&mut self) -> crate::Result<()> {
        self.wait_ready(true)
    }

    fn wait_ready(&mut self, all: bool) -> crate::Result<()> {
        let mut restarts = 0;
        loop {
            let mut ignored = Vec::new();
            self.drain(&mut |_, _| ignored.push(()))?;
            // One ready worker is enough to start: the others join as they come up (a fault
            // during start-up must not hold the whole pool back).
            let ready = self.slots.iter().filter(|s| s.ready).count();
            if (all && ready == self.slots.len()) || (!all && ready > 0) {
                return Ok(());
            }
            // The run loop's health check: exited, dead node, or silent past the start timeout.
            for i in self.failed_slots() {
                let limit = restarts >= 8 * self.slots.len();
                if let Ok(Some(status)) = self.slots[i].child.try_wait() {
                    // Killed from outside (a fault, an OOM kill): start it again, a few times.
                    // Exiting by itself means a bad binary or configuration: say so.
                    use std::os::unix::process::ExitStatusExt;
                    crate::ensure!(
                        status.signal().is_some() && !limit,
                        "worker {i} exited during start-up ({status})"
                    );
                }
                crate::ensure!(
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
    fn wait(&mut self, timeout: Duration) -> crate::Result<()> {
        // News already there (results streaming in, the common case under load): take it
        // without blocking.
        let mut beats = Vec::new();
        let _ = self.coord.try_wait(|ev| beats.push(ev.id.as_value()));
        if beats.is_empty() {
            // The listener's own timed wait: a waitset built for every wait (an epoll instance
            // created, attached, waited on and closed) was a third of the coordinator's CPU
            // outside the dataset. A signal interrupts the wait (EINTR, iceoryx2's `Interrupt`
            // error) and is seen by `check_signal`, as the waitset's termination request was.
            let _ = self
                .coord
                .timed_wait(|ev| beats.push(ev.id.as_value()), timeout);
        }
        self.saw_beats(beats);
        self.check_signal()
    }

    /// Records that the workers of these event ids (slot + 1) were heard from now.
    fn saw_beats(&mut self, beats: Vec<usize>) {
        let now = Instant::now();
        for b in beats {
            if let Some(s) = b.checked_sub(1).and_then(|i| self.slots.get_mut(i)) {
                s.last_seen = now;
            }
        }
    }

    /// [`crate::Error::Interrupted`] if a signal arrived and this pool handles them (the
    /// service's pool leaves them to the service, which drains).
    fn check_signal(&self) -> crate::Result<()> {
        if self.opts.handle_signals {
            crate::util::signal::check()
        } else {
            Ok(())
        }
    }

    /// Receives everything queued from all workers; READY is handled here, other messages are
    /// passed to `on` with the slot index.
    fn drain(&mut self, on: &mut dyn FnMut(usize, Received)) -> crate::Result<()> {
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
                        crate::bail!(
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
                        slot.send_order(&go_header(run_id), &[], &[])?;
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
    fn restart(&mut self, i: usize) -> crate::Result<Vec<(u64, u32)>> {
        let generation = self.slots[i].generation + 1;
        {
            let s = &mut self.slots[i];
            let _ = s.child.kill();
            let _ = s.child.wait();
        }
        // Reclaim the dead incarnation's resources (its node is now dead).
        cleanup_dead_nodes(&self.node, &self.prefix, UNSIZED_SEGMENT_AGE);
        let mut fresh = self.spawn(i, generation)?;
        fresh.self_exits = self.slots[i].self_exits;
        let old = std::mem::replace(&mut self.slots[i], fresh);
        Ok(old.outstanding)
    }

    /// iceoryx2's dead nodes, read at most every [`DEAD_SCAN`]: listing them parses every
    /// node's details file (TOML), and doing it at every wake-up took 18 % of the
    /// coordinator's CPU, taken from the workers on a 2-core machine.
    fn dead_nodes(&mut self) -> BTreeSet<String> {
        if let Some((t, dead)) = &self.dead_scan
            && t.elapsed() < DEAD_SCAN
        {
            return dead.clone();
        }
        let mut dead = BTreeSet::new();
        let cfg = self.node.config().clone();
        let _ = Node::<Ipc>::list(&cfg, |state| {
            if let NodeState::Dead(view) = &state
                && let Some(d) = view.details()
            {
                dead.insert(d.name().as_str().to_string());
            }
            CallbackProgression::Continue
        });
        self.dead_scan = Some((Instant::now(), dead.clone()));
        dead
    }

    /// [`Self::failed_slots`], at most every [`HEALTH_EVERY`] (none in between).
    fn failed_slots_due(&mut self) -> Vec<usize> {
        if self.health_at.is_some_and(|t| t.elapsed() < HEALTH_EVERY) {
            return Vec::new();
        }
        self.health_at = Some(Instant::now());
        self.failed_slots()
    }

    /// Slots whose worker died (exited, or its node is dead) or hung.
    fn failed_slots(&mut self) -> Vec<usize> {
        let dead_nodes = self.dead_nodes();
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
            let _ = s.send_order(&h, &[], &[]);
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

/// How often the health check reads iceoryx2's node list (a dead worker is noticed sooner by
/// its exit status; the list catches a node iceoryx2 declared dead while its process lingers).
const DEAD_SCAN: Duration = Duration::from_millis(200);

/// How often the run loop checks the workers' health: a check reaps each child (a system call
/// a worker) and formats each node's name, and at every wake-up (a few thousand a job) it was
/// a fifth of the coordinator's CPU outside the dataset. A dead worker is found 10 ms later.
const HEALTH_EVERY: Duration = Duration::from_millis(10);

struct Received {
    h: wire::ResultHeader,
    item: Option<(
        vfaug_protocol::episodes::EpisodeId,
        Result<vfaug_protocol::episodes::Episode, vfaug_protocol::episodes::FailReason>,
    )>,
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.shutdown();
        self.slots.clear();
        cleanup_dead_nodes(&self.node, &self.prefix, Duration::ZERO);
        // The remaining fields drop next; `_files` removes what iceoryx2 leaves behind.
    }
}

mod dispatch;
pub mod limits;
mod slot;

pub use slot::worker_binary;
mod stale;

use slot::{Slot, go_header};
pub use stale::{Stale, clean_stale_runs, stale_runs};
use stale::{UNSIZED_SEGMENT_AGE, cleanup_dead_nodes};
