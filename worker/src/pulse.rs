//! A liveness pulse from inside long items. The pool detects a hung worker by its silence, and a
//! worker can only speak between control steps: an item (a Diffusion Policy episode in a debug
//! build, a rollout on an oversubscribed machine) may run longer than the hang timeout. The
//! environment calls [`tick`] once per control step; the pool worker installs a closure that
//! heartbeats when one is due. A stopped process (SIGSTOP) or a step that never returns still
//! goes silent, which is what the hang detection is for.
//!
//! Thread-local, so the environment stays `Send` and free of transport types; nothing is
//! installed outside the pool worker, where `tick` costs one thread-local read.

use std::cell::RefCell;

type Pulse = Box<dyn FnMut()>;

thread_local! {
    static PULSE: RefCell<Option<Pulse>> = const { RefCell::new(None) };
}

/// Installs `f` as this thread's pulse until the returned guard is dropped.
#[must_use = "the pulse is removed when the guard is dropped"]
pub fn install(f: impl FnMut() + 'static) -> Guard {
    PULSE.with(|p| *p.borrow_mut() = Some(Box::new(f)));
    Guard(())
}

/// Removes the pulse (and drops what it captured) when dropped.
#[derive(Debug)]
pub struct Guard(());

impl Drop for Guard {
    fn drop(&mut self) {
        // Taken out first so the closure is dropped outside the borrow.
        let f = PULSE.with(|p| p.borrow_mut().take());
        drop(f);
    }
}

/// Calls this thread's pulse, if any.
pub fn tick() {
    PULSE.with(|p| {
        // A pulse that itself steps an environment would re-enter: skip rather than panic.
        if let Ok(mut g) = p.try_borrow_mut()
            && let Some(f) = g.as_mut()
        {
            f()
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;
    use std::rc::Rc;

    #[test]
    fn pulse_runs_while_installed_and_not_after() {
        let n = Rc::new(Cell::new(0));
        tick();
        {
            let m = Rc::clone(&n);
            let _g = install(move || m.set(m.get() + 1));
            tick();
            tick();
        }
        tick();
        assert_eq!(n.get(), 2);
        assert_eq!(Rc::strong_count(&n), 1, "the guard drops the closure");
    }
}
