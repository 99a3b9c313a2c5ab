//! Running a job on the pool: the dispatch window, accepting results in index order, and
//! redispatching the shards of a dead or hung worker.

use super::*;
use crate::exec::executor::{ExecStats, Executor, Target};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::time::{Duration, Instant};
use vfaug_protocol::Config;
use vfaug_protocol::wire::{self, OrderHeader, WIRE_VERSION, result_kind};
use vfaug_worker::eval::{EvalOutcome, Phase};
use vfaug_worker::job::{ItemResult, JobKind, RolloutInfo, item_id};

/// How a job's items are cut into shards: `s` items a shard, except single-item shards for the
/// last `tail` items before the job's expected end (its target when every item is kept).
///
/// Why: the end of a phase waits for its last shard, and with two 10 ms demonstrations a shard
/// one worker sat alone for 20 ms at the end of the demonstration phase of the pool benchmark's
/// job. Shards of one item everywhere cost a message an item; only the end needs them. The
/// layout does not change a result (each item is computed from its index alone).
#[derive(Debug, Clone, Copy)]
struct Layout {
    s: u64,
    /// Items before the single-item shards (a multiple of `s`).
    a: u64,
    /// The expected end: single-item shards cover `a..e`, shards of `s` follow up to `n`.
    e: u64,
    n: u64,
}

impl Layout {
    fn new(s: u64, tail: u64, expected_end: u64, n: u64) -> Self {
        let e = expected_end.min(n);
        let a = e.saturating_sub(tail) / s * s;
        Self { s, a, e, n }
    }

    fn shards(&self) -> u64 {
        self.a / self.s + (self.e - self.a) + (self.n - self.e).div_ceil(self.s)
    }

    /// The first item (from the job's start) and item count of shard `local`.
    fn range(&self, local: u64) -> (u64, u64) {
        let (n1, n2) = (self.a / self.s, self.e - self.a);
        if local < n1 {
            (local * self.s, self.s)
        } else if local < n1 + n2 {
            (self.a + local - n1, 1)
        } else {
            let first = self.e + (local - n1 - n2) * self.s;
            (first, self.s.min(self.n - first))
        }
    }

    /// Shards whose first item is before item `h`.
    fn shards_before(&self, h: u64) -> u64 {
        let n1 = self.a / self.s;
        let k = if h <= self.a {
            h.div_ceil(self.s)
        } else if h <= self.e {
            n1 + (h - self.a)
        } else {
            n1 + (self.e - self.a) + (h - self.e).div_ceil(self.s)
        };
        k.min(self.shards())
    }
}

struct JobState<'a> {
    kind: &'a JobKind,
    seed: u64,
    base: u64,
    /// Index of the job's first item (non-zero for a [`Target::Range`]).
    first_item: u64,
    layout: Layout,
    attempts: HashMap<u64, u32>,
    partial: HashMap<u64, Vec<ItemResult>>,
    committed: BTreeMap<u64, Vec<ItemResult>>,
    pending: BTreeSet<u64>,
    next_new: u64,
    merge_front: u64,
    /// The active workers' time without a shard in this run so far.
    idle: IdleClock,
}

/// The active workers' time without a shard: the integral of `active − busy` over the run, where
/// `busy` is the workers holding a shard. Per worker it would count a spare's idle run as lost,
/// and lose track where a spare takes over from a restarted worker.
struct IdleClock {
    active: usize,
    /// Since when `busy` workers have held shards.
    at: Instant,
    busy: usize,
    us: f64,
}

impl IdleClock {
    /// From `now` on, `busy` workers hold shards.
    fn tick(&mut self, now: Instant, busy: usize) {
        let idle = self.active.saturating_sub(self.busy) as f64;
        self.us += idle * (now - self.at).as_secs_f64() * 1e6;
        (self.at, self.busy) = (now, busy);
    }
}

impl JobState<'_> {
    fn shard_range(&self, local: u64) -> (u64, u64) {
        let (first, count) = self.layout.range(local);
        (self.first_item + first, count)
    }
}

impl Executor for Pool {
    fn run(
        &mut self,
        cfg: &Config,
        seed: u64,
        kind: &JobKind,
        target: Target,
        sink: &mut dyn FnMut(ItemResult) -> crate::Result<()>,
    ) -> crate::Result<ExecStats> {
        crate::ensure!(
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
        let expected_end = match target {
            Target::Kept { n, .. } => n,
            _ => n_items,
        };
        let active = self.active();
        let tail = (active * self.opts.inflight) as u64 * s;
        let layout = Layout::new(s, tail, expected_end, n_items);
        let n_shards = layout.shards();
        let mut st = JobState {
            kind,
            seed,
            base: self.next_shard_base,
            first_item: target.start(),
            layout,
            attempts: HashMap::new(),
            partial: HashMap::new(),
            committed: BTreeMap::new(),
            pending: BTreeSet::new(),
            next_new: 0,
            merge_front: 0,
            idle: IdleClock {
                active,
                at: Instant::now(),
                busy: 0,
                us: 0.0,
            },
        };
        self.next_shard_base += n_shards;
        // Shards of an earlier job left by a run that failed: forget them (their results are
        // stale), or they would hold places a spare could take.
        for slot in &mut self.slots {
            slot.outstanding.retain(|(shard, _)| *shard >= st.base);
        }
        let t0 = Instant::now();
        st.idle.tick(t0, self.busy());
        let window = (active * self.opts.inflight * 2).max(4) as u64;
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
            for i in self.failed_slots_due() {
                self.slots[i].count_self_exit(i, &self.worker_bin)?;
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
            // 4. Dispatch, no further ahead than the target needs at the success rate so far:
            // an item past it is work in-process would not do (up to a window of 16 items a
            // phase, 40 % of a 40-demo phase; measured in docs/generation-speed.md).
            let horizon = match target {
                Target::Kept { n, .. } => {
                    let rate = (kept + 1) as f64 / (attempted + 1) as f64;
                    attempted + (n.saturating_sub(kept) as f64 / rate.max(0.05)).ceil() as u64
                }
                _ => u64::MAX,
            };
            self.dispatch(&mut st, window, horizon)?;
            st.idle.tick(Instant::now(), self.busy());
            // 5. Wait for news.
            self.wait(Duration::from_millis(50))?;
        }
        // Anything still outstanding belongs to a finished job: forget it.
        let end = Instant::now();
        st.idle.tick(end, 0);
        for slot in &mut self.slots {
            slot.outstanding
                .retain(|(shard, _)| *shard >= st.base + n_shards);
        }
        self.stats.worker_idle_us += st.idle.us as u64;
        self.stats.run_us += (end - t0).as_micros() as u64;
        let mut out = self.stats;
        out.attempted = attempted;
        out.kept = kept;
        out.redispatched -= before.redispatched;
        out.rejected_messages -= before.rejected_messages;
        out.stale_messages -= before.stale_messages;
        out.run_us -= before.run_us;
        out.worker_idle_us -= before.worker_idle_us;
        Ok(out)
    }

    fn workers(&self) -> usize {
        self.slots.len()
    }

    fn active_workers(&self) -> usize {
        self.active()
    }

    fn render_threads(&self) -> usize {
        self.opts.render_threads.unwrap_or(self.slots.len()).max(1)
    }

    fn run_prefix(&self) -> Option<String> {
        Some(self.prefix.clone())
    }
}

impl Pool {
    /// CPU seconds the live workers have used so far (user + system, from /proc/PID/stat, at
    /// the kernel's clock-tick resolution); `None` where /proc cannot be read. Read twice
    /// around a run, it is what the workers spent on it, start-up left out.
    pub fn workers_cpu_seconds(&self) -> Option<f64> {
        self.slots
            .iter()
            .map(|s| vfaug_worker::procs::cpu_seconds(s.child.id()))
            .sum()
    }

    /// Workers holding a shard.
    fn busy(&self) -> usize {
        self.slots
            .iter()
            .filter(|s| !s.outstanding.is_empty())
            .count()
    }

    fn accept(&mut self, st: &mut JobState<'_>, slot: usize, r: Received) {
        let h = r.h;
        // Only the current attempt of a shard of this job, from the incarnation it went to.
        let local = match h.shard.checked_sub(st.base) {
            Some(l) if l < st.layout.shards() => l,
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
        let (first, count) = st.shard_range(local);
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
                    let sl = &mut self.slots[slot];
                    sl.self_exits = 0;
                    sl.outstanding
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

    /// Sends shards to workers with room: redispatches first, then new shards within `window`
    /// shards of the merge front whose first item is before `horizon` (items from the job's
    /// start). At most [`Pool::active`] workers hold shards at once, the first ready ones in slot
    /// order, so the spares stay idle until an active worker is lost.
    fn dispatch(&mut self, st: &mut JobState<'_>, window: u64, horizon: u64) -> crate::Result<()> {
        // Shards still to send: at the end of a job, one queued behind a busy worker's shard
        // would wait there while another worker runs dry.
        let left = |st: &JobState<'_>| {
            st.pending.len() as u64 + st.layout.shards_before(horizon).saturating_sub(st.next_new)
        };
        let active = self.active();
        let mut busy = self.busy();
        for i in 0..self.slots.len() {
            while self.slots[i].ready
                && self.slots[i].outstanding.len() < self.opts.inflight
                && if self.slots[i].outstanding.is_empty() {
                    busy < active
                } else {
                    left(st) >= active as u64
                }
            {
                let local = if let Some(l) = st.pending.pop_first() {
                    l
                } else if st.next_new < st.layout.shards()
                    && st.next_new < st.merge_front + window
                    && st.layout.range(st.next_new).0 < horizon
                {
                    st.next_new += 1;
                    st.next_new - 1
                } else {
                    return Ok(());
                };
                let attempt = st.attempts.get(&local).map_or(0, |a| a + 1);
                st.attempts.insert(local, attempt);
                let (first, count) = st.shard_range(local);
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
                let payload = vfaug_worker::order::encode(st.kind, &mut h, first, count);
                let slot = &mut self.slots[i];
                if slot.outstanding.is_empty() {
                    let now = Instant::now();
                    slot.last_progress = now;
                    busy += 1;
                    st.idle.tick(now, busy);
                }
                slot.outstanding.push((h.shard, attempt));
                let sent = if payload.path.is_empty() {
                    slot.send_order(&h, &payload.refs, &payload.tail)?
                } else {
                    slot.send_bytes(&h, &payload.path)?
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

#[cfg(test)]
mod tests {
    use super::Layout;

    #[test]
    fn shard_layout_tiles_the_items_in_order_with_single_item_shards_before_the_end() {
        for (s, tail, end, n) in [
            (2, 8, 40, 82),
            (2, 8, 160, 160),
            (2, 8, 3, 3),
            (2, 8, 0, 0),
            (3, 4, 10, 25),
            (1, 4, 10, 10),
            (2, 0, 7, 7),
            (4, 8, 50, 30),
        ] {
            let l = Layout::new(s, tail, end, n);
            let mut next = 0;
            for local in 0..l.shards() {
                let (first, count) = l.range(local);
                assert_eq!(first, next, "{l:?} shard {local}");
                assert!(count >= 1 && count <= s, "{l:?} shard {local}");
                let single_zone = first >= l.a && first < l.e;
                assert!(!single_zone || count == 1, "{l:?} shard {local}");
                next += count;
            }
            assert_eq!(next, n, "{l:?}");
            for h in 0..=n + 3 {
                let before = (0..l.shards()).filter(|&k| l.range(k).0 < h).count() as u64;
                assert_eq!(l.shards_before(h), before, "{l:?} h {h}");
            }
            // The last `tail` items before the end (or all of them) are single-item shards.
            let e = end.min(n);
            assert!(l.a <= e && e.saturating_sub(l.a) >= tail.min(e), "{l:?}");
        }
    }
}
