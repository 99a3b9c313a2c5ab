//! One worker of the pool as the coordinator sees it: its process and channels, the shards it
//! holds, and sending it an order.

use std::path::Path;
use std::process::Child;
use std::time::Instant;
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
