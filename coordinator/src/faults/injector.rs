//! The fault injector: SIGKILL, SIGSTOP/SIGCONT of the pool's workers at random times from a
//! seeded schedule, on a background thread, counted by kind.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use vfaug_protocol::{Domain, Rng};
use vfaug_worker::procs::{self, Sig};

/// Faults injected, by kind.
#[derive(Debug, Default)]
pub(crate) struct Counts {
    pub(crate) kills: AtomicU64,
    pub(crate) pauses: AtomicU64,
    pub(crate) hangs: AtomicU64,
}

impl Counts {
    pub(crate) fn get(&self) -> [u64; 3] {
        [
            self.kills.load(Ordering::Relaxed),
            self.pauses.load(Ordering::Relaxed),
            self.hangs.load(Ordering::Relaxed),
        ]
    }
}

/// Injects faults into the `vfaug-worker` children of whatever `parents` returns, from a
/// background thread, until dropped. Every worker it stopped is continued at the end, so none
/// is left stopped by the injector itself.
pub(crate) struct Injector {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Injector {
    pub(crate) fn start(
        parents: Arc<dyn Fn() -> Vec<u32> + Send + Sync>,
        counts: Arc<Counts>,
        interval: Duration,
        hang_timeout: Duration,
        seed: u64,
        budget: u64,
    ) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let thread = std::thread::spawn(move || {
            // The schedule is seeded (the data never depends on it: that is what is tested).
            let mut rng = Rng::for_item(seed, Domain::Eval, &[0x57e5]);
            let mut stopped = Vec::new();
            let mut paused: Vec<(u32, Instant)> = Vec::new();
            // A budget per round: where an item outlasts the mean time between faults (a slow
            // build, many workers on few cores) faults without end would leave no worker alive
            // long enough to finish one, and the round would never end.
            while !s.load(Ordering::Relaxed) && counts.get().iter().sum::<u64>() < budget {
                let jitter = 0.5 + rng.unit();
                std::thread::sleep(interval.mul_f64(jitter));
                let now = Instant::now();
                paused.retain(|&(pid, until)| {
                    if now >= until {
                        procs::send(pid, Sig::Cont);
                        false
                    } else {
                        true
                    }
                });
                let parents = parents();
                // A hung worker the pool has killed is gone; one whose coordinator was killed
                // can never be reaped by it, so it is continued (and exits by itself).
                stopped.retain(|&pid| {
                    let ours = procs::parent_of(pid).is_some_and(|pp| parents.contains(&pp));
                    if procs::alive(pid) && !ours {
                        procs::send(pid, Sig::Cont);
                    }
                    ours && procs::alive(pid)
                });
                let workers: Vec<u32> = parents
                    .iter()
                    .flat_map(|&p| procs::children_named(p, "vfaug-worker"))
                    .filter(|p| !stopped.contains(p) && !paused.iter().any(|(q, _)| q == p))
                    .collect();
                if workers.is_empty() {
                    continue;
                }
                let victim = workers[(rng.unit() * workers.len() as f64) as usize % workers.len()];
                let u = rng.unit();
                if u < 0.5 {
                    if procs::send(victim, Sig::Kill) {
                        counts.kills.fetch_add(1, Ordering::Relaxed);
                    }
                } else if u < 0.8 {
                    // A pause well inside the hang timeout: not a failure.
                    let d = hang_timeout.mul_f64(0.05 + 0.25 * rng.unit());
                    if procs::send(victim, Sig::Stop) {
                        paused.push((victim, now + d));
                        counts.pauses.fetch_add(1, Ordering::Relaxed);
                    }
                } else if stopped.len() * 4 >= workers.len() + stopped.len() {
                    // At most a quarter of the pool hung at once, so the run still moves.
                    if procs::send(victim, Sig::Kill) {
                        counts.kills.fetch_add(1, Ordering::Relaxed);
                    }
                } else if procs::send(victim, Sig::Stop) {
                    stopped.push(victim);
                    counts.hangs.fetch_add(1, Ordering::Relaxed);
                }
            }
            // Nothing the injector stopped stays stopped (the pool has killed most of them).
            for pid in paused.into_iter().map(|(p, _)| p).chain(stopped) {
                procs::send(pid, Sig::Cont);
            }
        });
        Self {
            stop,
            thread: Some(thread),
        }
    }

    /// Stops injecting and continues every worker it left stopped.
    pub(crate) fn finish(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Injector {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
