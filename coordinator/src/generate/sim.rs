//! `vfaug sim`: scripted grasp episodes on randomized cube poses, with grasp-quality statistics.

use vfaug_protocol::{Domain, Rng, TaskConfig};
use vfaug_worker::math::Fnv;
use vfaug_worker::{CubeLiftEnv, InitialState, ScriptedParams, run_scripted};

/// What a batch of scripted episodes measured.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSummary {
    /// Episodes run.
    pub episodes: u64,
    /// Episodes that lifted the cube.
    pub successes: u64,
    /// Worst slip during a lift (m).
    pub max_slip: f32,
    /// Worst finger–cube interpenetration (m).
    pub max_penetration: f32,
    /// Control steps run in all.
    pub control_steps: u64,
    /// Hash over every episode's final state hash, in episode order.
    pub run_hash: u64,
    /// Ids of failed episodes.
    pub failed: Vec<u64>,
}

/// Runs `episodes` scripted episodes; episode `i` draws its cube pose from (seed, i) alone.
pub fn run_episodes(
    cfg: &TaskConfig,
    seed: u64,
    episodes: u64,
    mut on_done: impl FnMut(),
) -> SimSummary {
    let mut env = CubeLiftEnv::new(cfg);
    let mut s = SimSummary {
        episodes,
        successes: 0,
        max_slip: 0.0,
        max_penetration: 0.0,
        control_steps: 0,
        run_hash: 0,
        failed: Vec::new(),
    };
    let mut h = Fnv::default();
    for i in 0..episodes {
        let mut rng = Rng::for_item(seed, Domain::Sim, &[i]);
        env.reset(&InitialState::sample_home(cfg, &mut rng));
        let e = run_scripted(&mut env, ScriptedParams::default());
        if e.success {
            s.successes += 1;
        } else {
            s.failed.push(i);
        }
        s.max_slip = s.max_slip.max(e.max_slip);
        s.max_penetration = s.max_penetration.max(e.max_penetration);
        s.control_steps += e.steps as u64;
        h.u32(e.state_hash as u32);
        h.u32((e.state_hash >> 32) as u32);
        on_done();
    }
    s.run_hash = h.0;
    s
}
