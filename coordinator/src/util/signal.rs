//! SIGINT and SIGTERM, seen at any moment of a run.
//!
//! iceoryx2 keeps the last signal in a global that its own shared-memory creation clears
//! (`SignalHandler::call_and_fetch` around the `memset` of a new segment), and its WaitSet reports
//! only what is still there when it waits: a SIGINT that arrived while the pool spawned 40 workers
//! was lost, and the run finished with exit 0. So vfaug keeps its own flag, set by a handler
//! chained in front of iceoryx2's (which still runs, so a WaitSet in progress wakes up), and
//! never cleared.
//!
//! The flag is only worth setting while something polls it: a [`Region`] (the pool, a dataset
//! writer, the service) says so for its lifetime. Outside every region — a training loop, say —
//! the handler restores the default action and re-raises, so the process ends as it would
//! without vfaug's handler. A second signal always ends the process.

use std::sync::Once;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);
static REGIONS: AtomicUsize = AtomicUsize::new(0);
/// Sections inside a region that do not poll (training): a signal there ends the process.
static UNPOLLED: AtomicUsize = AtomicUsize::new(0);
/// The handlers that were installed before ours (iceoryx2's), by signal: SIGINT, SIGTERM.
static PREVIOUS: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];
static INSTALL: Once = Once::new();

const SIGNALS: [libc::c_int; 2] = [libc::SIGINT, libc::SIGTERM];

extern "C" fn on_signal(sig: libc::c_int) {
    let again = STOP.swap(true, Ordering::SeqCst);
    if again || REGIONS.load(Ordering::SeqCst) == 0 || UNPOLLED.load(Ordering::SeqCst) > 0 {
        // SAFETY: signal(2) and raise(3) are async-signal-safe.
        unsafe {
            libc::signal(sig, libc::SIG_DFL);
            libc::raise(sig);
        }
        return;
    }
    let slot = SIGNALS.iter().position(|&s| s == sig).unwrap_or(0);
    let prev = PREVIOUS[slot].load(Ordering::SeqCst);
    if prev != 0 {
        // SAFETY: `prev` was read from sigaction as a plain handler (no SA_SIGINFO), neither
        // SIG_DFL nor SIG_IGN: iceoryx2's `capture_signal(int)`.
        let f: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(prev) };
        f(sig);
    }
}

/// Installs the handler (once; later calls do nothing). iceoryx2's handler is installed first,
/// so that it cannot replace ours later and ours can hand the signal on to it.
pub fn install() {
    INSTALL.call_once(|| {
        // Creates iceoryx2's signal handler (it registers SIGINT and SIGTERM on creation).
        let _ = iceoryx2_bb_posix::signal::SignalHandler::last_signal();
        for (i, &sig) in SIGNALS.iter().enumerate() {
            // SAFETY: plain sigaction calls on zeroed structs; the handler only touches atomics
            // and async-signal-safe functions.
            unsafe {
                let mut old: libc::sigaction = std::mem::zeroed();
                let mut new: libc::sigaction = std::mem::zeroed();
                new.sa_sigaction = on_signal as *const () as libc::sighandler_t;
                new.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut new.sa_mask);
                if libc::sigaction(sig, &new, &mut old) != 0 {
                    continue;
                }
                let h = old.sa_sigaction;
                let plain = old.sa_flags & libc::SA_SIGINFO == 0;
                if plain && h != libc::SIG_DFL && h != libc::SIG_IGN {
                    PREVIOUS[i].store(h, Ordering::SeqCst);
                }
            }
        }
    });
}

/// Whether SIGINT or SIGTERM arrived since [`install`].
pub fn requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// [`crate::Error::Interrupted`] once a signal arrived.
pub fn check() -> crate::Result<()> {
    if requested() {
        Err(crate::Error::Interrupted)
    } else {
        Ok(())
    }
}

/// While one lives, a signal only sets the flag: its owner polls it and stops cleanly.
#[derive(Debug)]
pub struct Region(());

impl Region {
    /// Enters a region (installing the handler if need be).
    pub fn enter() -> Self {
        install();
        REGIONS.fetch_add(1, Ordering::SeqCst);
        Region(())
    }
}

impl Drop for Region {
    fn drop(&mut self) {
        REGIONS.fetch_sub(1, Ordering::SeqCst);
    }
}

/// While one lives, a signal ends the process as it would without vfaug's handler, even inside
/// a [`Region`]: for work that runs for minutes without polling, such as training a policy while
/// a study keeps its worker pool open (a SIGTERM there waited for the model to finish). What the
/// abrupt end leaves (the pool's shared-memory files, a temporary) is what a SIGKILL leaves, and
/// the next run or `vfaug clean` removes it; the workers exit when they see the coordinator gone.
#[derive(Debug)]
pub struct Unpolled(());

impl Unpolled {
    /// Enters an unpolled section; a signal already flagged ends the process now.
    pub fn enter() -> Self {
        install();
        UNPOLLED.fetch_add(1, Ordering::SeqCst);
        if requested() {
            // SAFETY: plain libc calls; SIGTERM's default action ends the process.
            unsafe {
                libc::signal(libc::SIGTERM, libc::SIG_DFL);
                libc::raise(libc::SIGTERM);
            }
        }
        Unpolled(())
    }
}

impl Drop for Unpolled {
    fn drop(&mut self) {
        UNPOLLED.fetch_sub(1, Ordering::SeqCst);
    }
}
