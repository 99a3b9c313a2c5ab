//! Rollout starts without replay: the demonstration's world state at the steps its rollouts
//! start from, saved while the demonstration itself runs.
//!
//! A rollout around demonstration d starts from d's world at a step j (then displaces the end
//! effector or re-places the cube). Replaying d's first j actions gives that state bit for bit,
//! but costs j control steps of physics, a quarter of the main job's (docs/generation-speed.md).
//! The steps j are known before anything runs: they are the first draws of each rollout's
//! random stream ([`crate::rollout::start_step`]). So the demonstration job snapshots the world
//! at the steps of the rollouts it will have (`k < `[`rounds`]), and the rollout restores one.
//!
//! The store is a cache, never a source of truth: a state it does not hold (a demonstration read
//! from a file, a round beyond [`rounds`], another worker's snapshot that is not there) is
//! replayed, which gives the same bits. In one process the store is a map; a pool's workers
//! share theirs as files in /dev/shm named by the run's prefix (written to a temporary name and
//! renamed, removed with the run's other files), so a rollout finds the state whichever worker
//! ran the demonstration. A snapshot is postcard bytes of rapier's serde state; restoring those
//! continues bit-identically (tests/determinism.rs).

use crate::math::Fnv;
use crate::sim::{CubeLiftEnv, Snapshot};
use std::collections::HashMap;
use vfaug_protocol::Config;
use vfaug_protocol::episodes::Episode;

/// Set to 1 to replay every start (the reference the store is measured and tested against).
pub const REPLAY_ENV: &str = "VFAUG_REPLAY_STARTS";

/// Where the snapshots live.
#[derive(Debug)]
enum Backing {
    /// Nothing is kept: every start is replayed.
    None,
    /// In this process, encoded: a third of the memory of the states themselves (13 KB a
    /// state, 36.7 against 26.4 MB peak for the default job), for 1 % of its CPU.
    Memory(HashMap<(u64, u32), Vec<u8>>),
    /// Files `/dev/shm/<prefix>start_<key>_<j>.vfsnap`, shared by a pool's workers.
    Shared(String),
}

/// Counts of how starts were reached (reported by benchmarks and the profile).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct StartStats {
    /// Starts restored from a snapshot.
    pub restored: u64,
    /// Starts reached by replay.
    pub replayed: u64,
    /// Control steps replayed for them.
    pub replayed_steps: u64,
    /// Snapshots saved.
    pub saved: u64,
    /// Copies of the physics the demonstrations took for them (more than saved where a start
    /// step depends on the demonstration's lift step, not known until it has run).
    pub copied: u64,
}

/// The store of demonstration states at rollout starts.
#[derive(Debug)]
pub struct Starts {
    backing: Backing,
    /// What happened so far.
    pub stats: StartStats,
}

impl Default for Starts {
    fn default() -> Self {
        Self::in_memory()
    }
}

fn replay_forced() -> bool {
    std::env::var(REPLAY_ENV).is_ok_and(|v| v == "1")
}

impl Starts {
    /// A store that keeps nothing: every start is replayed.
    pub fn none() -> Self {
        Self {
            backing: Backing::None,
            stats: StartStats::default(),
        }
    }

    /// A store in this process (none if [`REPLAY_ENV`] is set).
    pub fn in_memory() -> Self {
        if replay_forced() {
            return Self::none();
        }
        Self {
            backing: Backing::Memory(HashMap::new()),
            stats: StartStats::default(),
        }
    }

    /// A store shared by the processes of the run with this iceoryx2 prefix (none if
    /// [`REPLAY_ENV`] is set).
    pub fn shared(prefix: &str) -> Self {
        if replay_forced() {
            return Self::none();
        }
        Self {
            backing: Backing::Shared(prefix.to_string()),
            stats: StartStats::default(),
        }
    }

    /// Whether anything is kept at all.
    pub fn keeps(&self) -> bool {
        !matches!(self.backing, Backing::None)
    }

    fn path(prefix: &str, key: u64, j: u32) -> std::path::PathBuf {
        format!("/dev/shm/{prefix}start_{key:016x}_{j}.vfsnap").into()
    }

    /// Saves `snap`, the world of the demonstration with `key` before its action `j`. A store
    /// that cannot write (a full /dev/shm) keeps nothing: the start will be replayed.
    pub fn put(&mut self, key: u64, j: u32, snap: &Snapshot) {
        match &mut self.backing {
            Backing::None => return,
            Backing::Memory(m) => {
                m.insert((key, j), snap.to_bytes());
            }
            Backing::Shared(prefix) => {
                let bytes = snap.to_bytes();
                if !room_for(bytes.len()) {
                    return;
                }
                let path = Self::path(prefix, key, j);
                // Not episodes::temp_path's `.<name>.<pid>.tmp`: the temporary must start with
                // the run's prefix too, so a killed writer's is removed with the run's files.
                let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
                if std::fs::write(&tmp, &bytes).is_err() || std::fs::rename(&tmp, &path).is_err() {
                    let _ = std::fs::remove_file(&tmp);
                    return;
                }
            }
        }
        self.stats.saved += 1;
    }

    fn get(&self, key: u64, j: u32) -> Option<Snapshot> {
        match &self.backing {
            Backing::None => None,
            Backing::Memory(m) => m.get(&(key, j)).and_then(|b| Snapshot::from_bytes(b)),
            Backing::Shared(prefix) => std::fs::read(Self::path(prefix, key, j))
                .ok()
                .and_then(|b| Snapshot::from_bytes(&b)),
        }
    }

    /// Puts `env` in `demo`'s world before its action `j`: from a snapshot if the store holds
    /// one, else by replaying the first `j` actions (the same bits either way).
    pub fn restore(&mut self, cfg: &Config, env: &mut CubeLiftEnv, demo: &Episode, j: usize) {
        // The key hashes the whole demonstration: only worth it where something is kept.
        if j > 0
            && self.keeps()
            && let Some(s) = self.get(key(cfg, demo), j as u32)
        {
            env.restore_owned(s);
            self.stats.restored += 1;
            return;
        }
        crate::rollout::replay_to(env, demo, j);
        self.stats.replayed += 1;
        self.stats.replayed_steps += j as u64;
    }
}

/// Whether /dev/shm keeps half its size free after `len` more bytes: the pool's own segments
/// (a restarted worker's new ones) come first, the store only fills what is left of the other
/// half (a container's default /dev/shm is 64 MiB; the default dataset saves about 4 MB).
fn room_for(len: usize) -> bool {
    // SAFETY: a NUL-terminated path and a zeroed out-parameter.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c"/dev/shm".as_ptr(), &mut st) } != 0 {
        return false;
    }
    let (free, total) = (
        st.f_bavail.saturating_mul(st.f_frsize),
        st.f_blocks.saturating_mul(st.f_frsize),
    );
    free.saturating_sub(len as u64) >= total / 2
}

/// Removes the snapshot files of the run with this prefix (a long-lived pool between jobs; the
/// run's clean-up removes them with its other files anyway).
pub fn remove_shared(prefix: &str) {
    let head = format!("{prefix}start_");
    for f in crate::ipc::files_in_run_dirs(|n| n.starts_with(&head)) {
        let _ = std::fs::remove_file(f);
    }
}

/// The identity of a demonstration's world states: the task's physics, the initial state and
/// the actions (the state before action j depends on nothing else).
pub fn key(cfg: &Config, demo: &Episode) -> u64 {
    let mut h = Fnv(task_hash(&cfg.task));
    demo.init.iter().for_each(|&x| h.f32(x));
    h.u32(demo.actions.len() as u32);
    for a in &demo.actions {
        a.iter().for_each(|&x| h.f32(x));
    }
    h.0
}

/// The hash of the task's text, the first part of every [`key`]: formatting the task (its
/// floats) for every snapshot saved and restored cost more than the rest of the key.
fn task_hash(task: &vfaug_protocol::TaskConfig) -> u64 {
    thread_local! {
        static LAST: std::cell::RefCell<Option<(vfaug_protocol::TaskConfig, u64)>> =
            const { std::cell::RefCell::new(None) };
    }
    LAST.with_borrow_mut(|last| match last {
        Some((t, h)) if t == task => *h,
        _ => {
            let mut h = Fnv::default();
            for b in format!("{task:?}").bytes() {
                h.u32(b as u32);
            }
            *last = Some((task.clone(), h.0));
            h.0
        }
    })
}

/// Rollout rounds whose starts a demonstration saves: every demonstration gets ⌈rollouts /
/// demos⌉ rollouts when all succeed, and one round more covers the failures.
pub fn rounds(cfg: &Config) -> u32 {
    let (d, r) = (cfg.dataset.demos.max(1), cfg.dataset.rollouts);
    if r == 0 {
        0
    } else {
        (r.div_ceil(d) + 1) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pool's store: one worker saves, another process's store (the same prefix) restores the
    /// same world, and clearing the prefix removes the files (a served pool between jobs).
    #[test]
    fn shared_store_round_trips_between_stores_and_is_cleared() {
        let prefix = format!("vfaug_test_{}_starts_", std::process::id());
        let cfg = Config::default();
        let mut env = CubeLiftEnv::new(&cfg.task);
        let demo = Episode {
            id: vfaug_protocol::episodes::EpisodeId {
                source: vfaug_protocol::episodes::Source::Demo,
                demo_id: 0,
                k: 0,
            },
            success: true,
            init: [0.0, 0.0, 0.2, 0.0, 0.08, 0.05, 0.0, 0.0],
            obs: vec![[0.0; vfaug_protocol::layout::OBS_DIM]; 8],
            actions: vec![[0.0, 0.0, -0.01, 0.0, -1.0]; 8],
        };
        crate::rollout::replay_to(&mut env, &demo, 5);
        let want = env.state_hash();
        let mut a = Starts::shared(&prefix);
        if !a.keeps() {
            return; // VFAUG_REPLAY_STARTS=1 in the environment
        }
        if !room_for(1 << 16) {
            eprintln!("/dev/shm is more than half full: nothing to test here");
            return;
        }
        a.put(key(&cfg, &demo), 5, &env.snapshot());
        assert_eq!(a.stats.saved, 1);
        let mut b = Starts::shared(&prefix);
        let mut other = CubeLiftEnv::new(&cfg.task);
        b.restore(&cfg, &mut other, &demo, 5);
        assert_eq!((b.stats.restored, other.state_hash()), (1, want));
        remove_shared(&prefix);
        b.restore(&cfg, &mut other, &demo, 5);
        assert_eq!((b.stats.replayed, b.stats.replayed_steps), (1, 5));
        assert_eq!(other.state_hash(), want);
    }
}
