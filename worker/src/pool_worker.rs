//! The worker process loop: open the run's services, handshake READY/GO, then wait on a WaitSet
//! (wake-up event + heartbeat interval, never spinning), run each shard it is given item by item,
//! stream the results with backpressure, and send DONE(n). It heartbeats while idle, between
//! items and, through [`crate::pulse`], from inside an item at every control step, and exits cleanly — dropping its ports so no shared-memory files are left — when told to,
//! when the coordinator process is gone, or when a send cannot be delivered within the deadline.

use crate::CubeLiftEnv;
use crate::ipc::{self, Ipc, IpcError, PoolSizes, ice};
use crate::job::{Cache, ItemResult, JobKind, run_item};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use std::cell::Cell;
use std::rc::Rc;
use std::time::{Duration, Instant};
use vfaug_protocol::Config;
use vfaug_protocol::wire::{
    self, OrderHeader, ResultHeader, WIRE_VERSION, item_payload_len, order_kind, result_kind,
};

/// What the coordinator tells a worker on its command line.
#[derive(Debug, Clone)]
pub struct WorkerArgs {
    /// Run id (checked in every message).
    pub run_id: u64,
    /// The run's iceoryx2 prefix.
    pub prefix: String,
    /// Worker slot.
    pub slot: usize,
    /// Incarnation of the slot.
    pub generation: u32,
    /// Configuration file.
    /// The configuration file, or `-`: read it from stdin.
    pub config: std::path::PathBuf,
    /// Coordinator process id: the worker exits when its parent is no longer this process.
    pub parent: u32,
    /// Pool sizes.
    pub slots: usize,
    /// Items per shard.
    pub shard_size: usize,
    /// Result buffer per worker.
    pub result_buffer: usize,
}

/// Why the worker stopped.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// Transport failure.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The configuration could not be loaded.
    #[error(transparent)]
    Config(#[from] vfaug_protocol::ConfigError),
    /// A send could not be delivered (the coordinator is gone or stuck).
    #[error("the coordinator does not take results any more: {0}")]
    Undeliverable(String),
    /// An item could not be computed (e.g. an unreadable checkpoint).
    #[error(transparent)]
    Item(#[from] crate::job::JobError),
    /// The test hook `VFAUG_TEST_EXIT_ON_SHARD`: a worker that exits by itself on every shard.
    #[error("exiting on shard {0} (the exit-on-shard test hook)")]
    TestExit(u64),
}

/// How long a blocked send waits before the worker gives up.
pub const SEND_DEADLINE: Duration = Duration::from_secs(5);
/// Heartbeat period.
pub const HEARTBEAT: Duration = Duration::from_millis(200);

fn beat(
    coord: &iceoryx2::port::notifier::Notifier<Ipc>,
    last: &Cell<Instant>,
    slot: usize,
    force: bool,
) {
    if force || last.get().elapsed() >= HEARTBEAT {
        let _ = coord.notify_with_custom_event_id(EventId::new(slot + 1));
        last.set(Instant::now());
    }
}

fn parent_alive(parent: u32) -> bool {
    std::os::unix::process::parent_id() == parent
}

struct Ports {
    orders: ipc::OrderSubscriber,
    results: ipc::ResultPublisher,
    wake: iceoryx2::port::listener::Listener<Ipc>,
    /// Shared with the in-item pulse.
    coord: Rc<iceoryx2::port::notifier::Notifier<Ipc>>,
}

struct Worker {
    args: WorkerArgs,
    cfg: Config,
    config_hash: u64,
    sizes: PoolSizes,
    env: CubeLiftEnv,
    cache: Cache,
    /// Shared with the in-item pulse.
    last_beat: Rc<Cell<Instant>>,
    /// Test hooks (fault injection for the stress suite), off unless the variables are set.
    hooks: TestHooks,
    items_sent: u64,
}

/// Fault-injection hooks for tests, read once from the environment:
/// `VFAUG_TEST_WIRE_VERSION=V` announces wire version V (a worker of another build);
/// `VFAUG_TEST_CORRUPT_EVERY=N` sends every N-th item with a malformed header;
/// `VFAUG_TEST_EXIT_ON_SHARD=1` exits with an error on receiving a shard (a worker that cannot
/// do its work: a checkpoint it cannot read, a build that does not fit the coordinator's).
#[derive(Debug, Default, Clone, Copy)]
struct TestHooks {
    wire_version: Option<u32>,
    corrupt_every: Option<u64>,
    exit_on_shard: bool,
}

impl TestHooks {
    /// In a test build (debug assertions on: `cargo build`, `cargo test`) only; a release
    /// binary has no fault hooks and reads no `VFAUG_TEST_*` variable.
    #[cfg(debug_assertions)]
    fn from_env() -> Self {
        let num = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<u64>().ok());
        Self {
            wire_version: num("VFAUG_TEST_WIRE_VERSION").map(|v| v as u32),
            corrupt_every: num("VFAUG_TEST_CORRUPT_EVERY").filter(|&n| n > 0),
            exit_on_shard: num("VFAUG_TEST_EXIT_ON_SHARD").is_some_and(|n| n != 0),
        }
    }

    #[cfg(not(debug_assertions))]
    fn from_env() -> Self {
        Self::default()
    }
}

impl Worker {
    fn beat(&mut self, p: &Ports, force: bool) {
        beat(&p.coord, &self.last_beat, self.args.slot, force);
    }

    fn send(
        &mut self,
        p: &Ports,
        h: ResultHeader,
        item: Option<&ItemResult>,
    ) -> Result<(), WorkerError> {
        let steps = item
            .and_then(|r| r.outcome.as_ref().ok())
            .map_or(0, |e| e.actions.len());
        let len = item_payload_len(steps).max(1);
        let mut s = p
            .results
            .loan_slice_uninit(len)
            .map_err(|e| WorkerError::Undeliverable(format!("loan: {e:?}")))?;
        *s.user_header_mut() = h;
        match item.and_then(|r| r.outcome.as_ref().ok()) {
            Some(ep) => wire::write_item_payload(s.payload_mut(), ep),
            None => wire::write_item_payload(s.payload_mut(), &crate::order::empty_episode()),
        }
        // SAFETY: write_item_payload initialises every byte of the payload.
        let s = unsafe { s.assume_init() };
        match s.send() {
            Ok(1) => {}
            Ok(n) => {
                return Err(WorkerError::Undeliverable(format!(
                    "delivered to {n} subscribers"
                )));
            }
            Err(e) => return Err(WorkerError::Undeliverable(format!("{e:?}"))),
        }
        self.beat(p, true);
        Ok(())
    }

    fn header(&self, kind: u32, o: &OrderHeader) -> ResultHeader {
        ResultHeader {
            version: WIRE_VERSION,
            kind,
            run_id: self.args.run_id,
            slot: self.args.slot as u32,
            attempt: o.attempt,
            shard: o.shard,
            ..Default::default()
        }
    }

    /// Runs one shard; returns false when the coordinator has gone.
    fn run_shard(
        &mut self,
        p: &Ports,
        o: &OrderHeader,
        kind: &JobKind,
    ) -> Result<bool, WorkerError> {
        for (seq, index) in (o.first_index..o.first_index + o.count).enumerate() {
            if !parent_alive(self.args.parent) {
                return Ok(false);
            }
            let r = match run_item(
                &self.cfg,
                &mut self.env,
                &mut self.cache,
                o.seed,
                kind,
                index,
            ) {
                Ok(r) => r,
                Err(e) => {
                    // E.g. an unreadable checkpoint: say so and stop; the coordinator reports it.
                    eprintln!("vfaug-worker {}: {e}", self.args.slot);
                    return Err(WorkerError::Item(e));
                }
            };
            let mut h = self.header(result_kind::ITEM, o);
            h.seq = seq as u32;
            h.index = index;
            h.source = r.id.source as u32;
            h.demo_id = r.id.demo_id;
            h.k = r.id.k;
            h.plan_us = (r.plan_ms * 1e3).clamp(0.0, u32::MAX as f64) as u32;
            if let Some(info) = r.rollout {
                h.uniform = info.uniform as u32;
                h.distance = info.distance;
            }
            if let Some(e) = r.eval {
                h.eval_flags = 1 | ((e.perturbed as u32) << 1);
                h.eval_phase_steps = e.phase as u32 | (e.steps << 8);
                h.eval_fired_at = e.fired_at.unwrap_or(u32::MAX);
            }
            match &r.outcome {
                Ok(ep) => {
                    h.status = 0;
                    h.steps = ep.actions.len() as u32;
                    h.init = ep.init;
                    if ep.success {
                        h.eval_flags |= vfaug_protocol::wire::SUCCESS_FLAG;
                    }
                }
                Err(vfaug_protocol::episodes::FailReason::Plan) => h.status = 1,
                Err(vfaug_protocol::episodes::FailReason::Execution) => h.status = 2,
            }
            self.items_sent += 1;
            if let Some(n) = self.hooks.corrupt_every
                && self.items_sent.is_multiple_of(n)
            {
                h.init[0] = f32::NAN;
            }
            self.send(p, h, Some(&r))?;
        }
        let mut done = self.header(result_kind::DONE, o);
        done.index = o.count;
        self.send(p, done, None)?;
        Ok(true)
    }
}

/// What one received order asks for.
enum Order {
    Go,
    Shutdown,
    Shard(OrderHeader, JobKind),
    Rejected(String),
}

fn decode_order(w: &Worker, h: &OrderHeader, payload: &[u8]) -> Order {
    if let Err(e) = wire::check_order_header(h, w.args.run_id, w.config_hash) {
        return Order::Rejected(e.to_string());
    }
    match h.kind {
        order_kind::GO => Order::Go,
        order_kind::SHUTDOWN => Order::Shutdown,
        _ => match crate::order::decode(h, payload, w.sizes.max_steps) {
            Ok(kind) => Order::Shard(*h, kind),
            Err(why) => Order::Rejected(why),
        },
    }
}

/// Runs the worker until shutdown.
pub fn run(args: WorkerArgs) -> Result<(), WorkerError> {
    let cfg = if args.config.as_os_str() == "-" {
        // The coordinator writes the configuration into our stdin and closes it: no file to
        // leave behind when a run is killed.
        let mut text = String::new();
        std::io::Read::read_to_string(&mut std::io::stdin(), &mut text).map_err(|error| {
            vfaug_protocol::ConfigError::Read {
                path: "<stdin>".into(),
                error,
            }
        })?;
        Config::from_toml_str(&text, "<stdin>")?
    } else {
        Config::load(&args.config)?
    };
    let config_hash = wire::config_hash(&cfg.to_toml_string());
    let sizes = PoolSizes::new(&cfg, args.slots, args.shard_size, args.result_buffer);
    let ice_cfg = ipc::run_config(&args.prefix)?;
    let tag = ipc::worker_tag(args.slot, args.generation);
    let node = ipc::node(&ice_cfg, &format!("w{}.{}", args.slot, args.generation))?;
    let orders_svc = ipc::orders_service(&node, &tag, &sizes, false)?;
    let results_svc = ipc::results_service(&node, &tag, &sizes, false)?;
    let wake_svc = ipc::wake_service(&node, &tag, false)?;
    let coord_svc = ipc::coordinator_service(&node, &sizes, false)?;
    let ports = Ports {
        orders: orders_svc
            .subscriber_builder()
            .buffer_size(sizes.order_buffer)
            .create()
            .map_err(ice("order subscriber"))?,
        results: ipc::publisher(&results_svc, sizes.result_bytes(), SEND_DEADLINE)?,
        wake: wake_svc
            .listener_builder()
            .create()
            .map_err(ice("wake listener"))?,
        coord: Rc::new(
            coord_svc
                .notifier_builder()
                .default_event_id(EventId::new(args.slot + 1))
                .create()
                .map_err(ice("coordinator notifier"))?,
        ),
    };
    let mut w = Worker {
        env: CubeLiftEnv::new(&cfg.task).without_penetration_query(),
        cache: Cache::with_starts(crate::starts::Starts::shared(&args.prefix)),
        cfg,
        config_hash,
        sizes,
        args,
        last_beat: Rc::new(Cell::new(Instant::now())),
        hooks: TestHooks::from_env(),
        items_sent: 0,
    };

    // Handshake: READY until the coordinator's subscriber is connected, then wait for GO.
    use iceoryx2::port::update_connections::UpdateConnections;
    let t0 = Instant::now();
    loop {
        let _ = ports.results.update_connections();
        let mut s = ports
            .results
            .loan_slice_uninit(1)
            .map_err(|e| WorkerError::Undeliverable(format!("loan: {e:?}")))?;
        *s.user_header_mut() = ResultHeader {
            version: w.hooks.wire_version.unwrap_or(WIRE_VERSION),
            kind: result_kind::READY,
            run_id: w.args.run_id,
            slot: w.args.slot as u32,
            index: w.args.generation as u64,
            ..Default::default()
        };
        let s = s.write_from_fn(|_| 0u8);
        match s.send() {
            Ok(1) => break,
            Ok(_) | Err(_) if t0.elapsed() < SEND_DEADLINE && parent_alive(w.args.parent) => {
                std::thread::sleep(Duration::from_millis(5))
            }
            other => return Err(WorkerError::Undeliverable(format!("READY: {other:?}"))),
        }
    }
    w.beat(&ports, true);
    // Declared after the ports, so dropped before them: the closure's share of the notifier
    // goes first and the ports are released in full on every exit path.
    let _pulse = {
        let (coord, last, slot) = (
            Rc::clone(&ports.coord),
            Rc::clone(&w.last_beat),
            w.args.slot,
        );
        crate::pulse::install(move || beat(&coord, &last, slot, false))
    };

    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(ice("waitset"))?;
    let wake_guard = waitset
        .attach_notification(&ports.wake)
        .map_err(ice("attach wake"))?;
    let _tick = waitset
        .attach_interval(HEARTBEAT)
        .map_err(ice("attach interval"))?;
    let mut go = false;
    loop {
        if !parent_alive(w.args.parent) {
            return Ok(());
        }
        let mut on_event = |id: WaitSetAttachmentId<Ipc>| {
            if id.has_event_from(&wake_guard) {
                let _ = ports.wake.try_wait(|_| {});
            }
            CallbackProgression::Continue
        };
        match waitset.wait_and_process_once_with_timeout(&mut on_event, HEARTBEAT) {
            Ok(WaitSetRunResult::TerminationRequest) => return Ok(()),
            // Signals keep their default actions in a worker (SIGINT and SIGTERM end it), so an
            // interrupted wait is a stop and continue (SIGSTOP/SIGCONT, a debugger): carry on.
            // Returning here made a continued worker exit 0 and be restarted.
            Ok(_) => {}
            Err(e) => return Err(ice("waitset wait")(e).into()),
        }
        w.beat(&ports, false);
        loop {
            let sample = match ports.orders.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => return Err(ice("receiving orders")(e).into()),
            };
            let order = decode_order(&w, sample.user_header(), sample.payload());
            drop(sample);
            match order {
                Order::Go => go = true,
                Order::Shutdown => return Ok(()),
                Order::Rejected(why) => {
                    eprintln!("vfaug-worker {}: rejected an order: {why}", w.args.slot)
                }
                Order::Shard(h, kind) => {
                    if !go {
                        eprintln!("vfaug-worker {}: shard before GO, ignored", w.args.slot);
                        continue;
                    }
                    if w.hooks.exit_on_shard {
                        return Err(WorkerError::TestExit(h.shard));
                    }
                    if !w.run_shard(&ports, &h, &kind)? {
                        return Ok(());
                    }
                }
            }
        }
    }
}
