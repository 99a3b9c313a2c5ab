//! One worker of the pool as the coordinator sees it: its binary, its process and channels
//! (started by `Pool::spawn`), the shards it holds, and sending it an order.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use vfaug_protocol::wire::{self, OrderHeader, WIRE_VERSION, order_kind};
use vfaug_worker::ipc::{self, Ipc};

pub(super) struct Slot {
    pub(super) generation: u32,
    pub(super) child: Child,
    pub(super) orders: ipc::OrderPublisher,
    pub(super) results: ipc::ResultSubscriber,
    pub(super) wake: iceoryx2::port::notifier::Notifier<Ipc>,
    pub(super) _services: (
        ipc::OrdersService,
        ipc::ResultsService,
        iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    ),
    pub(super) ready: bool,
    pub(super) started: Instant,
    pub(super) last_seen: Instant,
    /// (shard, attempt) dispatched to this incarnation and not yet committed.
    pub(super) outstanding: Vec<(u64, u32)>,
    /// It sent a malformed message or an inconsistent shard: restart it.
    pub(super) misbehaved: bool,
    /// Last dispatch to it or result from it: a worker that heartbeats but makes no progress
    /// on its shards for `10 × hang_timeout` is treated as hung too.
    pub(super) last_progress: Instant,
    /// Incarnations of this slot in a row that exited by themselves with a failure (a non-zero
    /// exit code, not a signal) without finishing a shard: carried over by a restart, reset by
    /// a finished shard.
    pub(super) self_exits: u32,
}

/// Exits by itself in a row after which a slot's worker is not restarted again: one or two can
/// be a passing failure (a file briefly missing), three of the same are the worker's own.
pub(super) const MAX_SELF_EXITS: u32 = 3;

impl Slot {
    /// Counts this worker (slot `i`) if it exited by itself with a failure (a non-zero exit
    /// code), and fails once one has done so [`MAX_SELF_EXITS`] times in a row without finishing
    /// a shard. A fault from outside (a kill, the OOM killer) is a signal and is restarted
    /// without limit; a worker that fails by itself — a checkpoint it cannot read, a
    /// `vfaug-worker` of another build that rejects it — fails the same way again, and
    /// restarting it forever would hang the run.
    pub(super) fn count_self_exit(&mut self, i: usize, worker_bin: &Path) -> crate::Result<()> {
        // Exit code 0 is a clean end, not a failure (a worker whose parent looked gone, say):
        // restarted like a kill.
        if let Ok(Some(status)) = self.child.try_wait()
            && status.code().is_some_and(|c| c != 0)
        {
            self.self_exits += 1;
            crate::ensure!(
                self.self_exits < MAX_SELF_EXITS,
                "worker {i} exited by itself {} times in a row without finishing a shard \
                 (last: {status}); its own message is above. A worker fails this way on a \
                 checkpoint it cannot read, or when {} is of another build than this vfaug: \
                 rebuild both",
                self.self_exits,
                worker_bin.display()
            );
        }
        Ok(())
    }

    pub(super) fn send_order(
        &mut self,
        h: &OrderHeader,
        refs: &[(u32, &vfaug_protocol::episodes::Episode)],
        tail: &[u8],
    ) -> crate::Result<bool> {
        let len = refs.iter().map(|(_, e)| wire::ref_len(e)).sum::<usize>() + tail.len();
        self.send_with(h, len, |dst| {
            wire::write_refs_and(dst, refs, tail);
        })
    }

    pub(super) fn send_bytes(&mut self, h: &OrderHeader, bytes: &[u8]) -> crate::Result<bool> {
        self.send_with(h, bytes.len(), |dst| {
            for (i, b) in dst.iter_mut().enumerate() {
                b.write(bytes.get(i).copied().unwrap_or(0));
            }
        })
    }

    /// Loans an order of `len` payload bytes, lets `fill` initialise every byte, sends it and wakes
    /// the worker. Returns whether the worker's subscriber got it.
    fn send_with(
        &mut self,
        h: &OrderHeader,
        len: usize,
        fill: impl FnOnce(&mut [core::mem::MaybeUninit<u8>]),
    ) -> crate::Result<bool> {
        let mut s = self
            .orders
            .loan_slice_uninit(len.max(1))
            .map_err(ipc::ice("loaning an order"))?;
        *s.user_header_mut() = *h;
        fill(s.payload_mut());
        // SAFETY: `fill` initialises every byte (both callers write the whole slice).
        let s = unsafe { s.assume_init() };
        let delivered = matches!(s.send(), Ok(1));
        let _ = self.wake.notify();
        Ok(delivered)
    }
}

/// The order that tells a ready worker the run has started.
pub(super) fn go_header(run_id: u64) -> OrderHeader {
    OrderHeader {
        version: WIRE_VERSION,
        kind: order_kind::GO,
        run_id,
        ..Default::default()
    }
}

/// The `vfaug-worker` binary: `VFAUG_WORKER`, else next to this executable.
pub fn worker_binary() -> crate::Result<PathBuf> {
    if let Some(p) = std::env::var_os("VFAUG_WORKER") {
        let p = PathBuf::from(p);
        crate::ensure!(
            p.is_file(),
            "the worker binary {} (from VFAUG_WORKER) is missing",
            p.display()
        );
        return Ok(p);
    }
    let exe = std::env::current_exe()?;
    let p = exe.with_file_name("vfaug-worker");
    crate::ensure!(
        p.exists(),
        "the worker binary {} is missing (build it with `cargo build --workspace --bins`, \
         set VFAUG_WORKER, or run with --in-process)",
        p.display()
    );
    Ok(p)
}

/// What starting a worker takes: the run's node, sizes, binary, id, prefix and configuration.
pub(super) struct Launch<'a> {
    pub(super) node: &'a iceoryx2::node::Node<Ipc>,
    pub(super) sizes: &'a ipc::PoolSizes,
    pub(super) worker_bin: &'a Path,
    pub(super) replay_starts: bool,
    pub(super) run_id: u64,
    pub(super) prefix: &'a str,
    pub(super) config_toml: &'a str,
}

impl Launch<'_> {
    /// Starts the worker process of `slot` (incarnation `generation`) with its orders, results
    /// and wake services; the worker reads the configuration from its stdin.
    pub(super) fn spawn(&self, slot: usize, generation: u32) -> crate::Result<Slot> {
        let tag = ipc::worker_tag(slot, generation);
        let orders_svc = ipc::orders_service(self.node, &tag, self.sizes, true)?;
        let results_svc = ipc::results_service(self.node, &tag, self.sizes, true)?;
        let wake_svc = ipc::wake_service(self.node, &tag, true)?;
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
        let mut cmd = Command::new(self.worker_bin);
        if self.replay_starts {
            cmd.env(vfaug_worker::starts::REPLAY_ENV, "1");
        }
        let mut child = cmd
            .args([
                "--run",
                &format!("{:x}", self.run_id),
                "--prefix",
                self.prefix,
                "--slot",
                &slot.to_string(),
                "--generation",
                &generation.to_string(),
                "--config",
                "-",
                "--parent",
                &std::process::id().to_string(),
                "--slots",
                &self.sizes.slots.to_string(),
                "--shard-size",
                &self.sizes.shard_size.to_string(),
                "--result-buffer",
                &self.sizes.result_buffer.to_string(),
            ])
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .spawn()
            .map_err(|e| crate::err!("starting {}: {e}", self.worker_bin.display()))?;
        // The configuration goes through the pipe (a few kB: well under the pipe's buffer, so
        // this does not wait for the worker); closing it ends the worker's read.
        if let Some(mut stdin) = child.stdin.take() {
            let _ = std::io::Write::write_all(&mut stdin, self.config_toml.as_bytes());
        }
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
            self_exits: 0,
        })
    }
}
