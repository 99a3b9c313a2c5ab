//! `vfaug bench`: performance as ratios measured in one run, reported as medians. One file a
//! subcommand (`vfaug bench sim` → [`sim`], …); the main job the pool benches time
//! (`timed_main_job`) is here.

pub mod field;
pub mod generate;
pub mod plan;
pub mod pool;
pub mod render;
pub mod sim;
pub mod train;

use rapier3d::math::Pose;
use serde_json::json;
use std::time::Instant;
use vfaug_protocol::{Domain, Rng, TaskConfig};
use vfaug_worker::{CubeLiftEnv, InitialState, ScriptedGrasp, ScriptedParams};

/// One recorded episode: its start and, per control step, the palm substep targets and the
/// finger-motor target.
pub(crate) struct Recorded {
    init: InitialState,
    steps: Vec<(Vec<Pose>, f32)>,
}

/// Runs the scripted episodes through the environment; returns control steps run.
pub(crate) fn run_env(
    env: &mut CubeLiftEnv,
    inits: &[InitialState],
    record: bool,
) -> (u64, Vec<Recorded>) {
    let mut steps = 0;
    let mut recs = Vec::new();
    for init in inits {
        env.reset(init);
        let mut ctrl = ScriptedGrasp::new(ScriptedParams::default());
        let mut rec = Recorded {
            init: *init,
            steps: Vec::new(),
        };
        while env.step_count() < env.config().horizon {
            let before = env.palm_pose();
            let a = ctrl.act(env);
            env.step(&a);
            if record {
                let poses = env.substep_poses(before, env.palm_pose());
                rec.steps.push((poses, env.opening_target()));
            }
            steps += 1;
            if env.success() && env.ee_pos().z >= ScriptedParams::default().lift_z - 1e-3 {
                break;
            }
        }
        recs.push(rec);
    }
    (steps, recs)
}

pub(crate) fn episode_inits(cfg: &TaskConfig, n: u64) -> Vec<InitialState> {
    (0..n)
        .map(|i| InitialState::sample_home(cfg, &mut Rng::for_item(0, Domain::Sim, &[i])))
        .collect()
}

/// One timed run of the main job.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TimedRun {
    /// Wall time, s.
    pub secs: f64,
    /// Transitions written.
    pub transitions: u64,
    /// The executor's statistics, summed over the job's phases.
    pub exec: crate::exec::ExecStats,
    /// The share of the CPU time asked for that the hypervisor kept during the run (NaN
    /// where unknown).
    pub steal: f64,
    /// CPU time of this process during the run (s; NaN where unknown): the whole job
    /// in-process, the coordinator's part on a pool. All of the process's threads count, so
    /// a run beside others in one process (`scaling`'s ceiling) has theirs in it too.
    pub own_cpu: f64,
    /// CPU time of the thread that ran the job (s; NaN where unknown): on a pool, the
    /// coordinator's loop without its camera render threads or its writer thread.
    pub main_cpu: f64,
    /// CPU time of the dataset's writer thread (s; NaN where it had none, in-process).
    pub writer_cpu: f64,
}

impl TimedRun {
    fn rate(&self) -> f64 {
        self.transitions as f64 / self.secs
    }

    /// This process's CPU time a transition, µs.
    fn own_cpu_us_per_transition(&self) -> f64 {
        1e6 * self.own_cpu / self.transitions.max(1) as f64
    }

    /// The job thread's CPU time a transition, µs.
    fn main_cpu_us_per_transition(&self) -> f64 {
        1e6 * self.main_cpu / self.transitions.max(1) as f64
    }

    /// The writer thread's CPU time a transition, µs (NaN without one).
    fn writer_cpu_us_per_transition(&self) -> f64 {
        1e6 * self.writer_cpu / self.transitions.max(1) as f64
    }
}

/// Runs the "w/ aug" dataset of `cfg` for `seed` on `exec` into a scratch file.
pub(crate) fn timed_main_job(
    cfg: &vfaug_protocol::Config,
    exec: &mut dyn crate::exec::Executor,
    seed: u64,
) -> crate::Result<TimedRun> {
    // Unique per call: the parallel ceiling of `bench pool` runs several at once.
    static CALLS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("vfaug-bench-{}-{call}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("bench.mcap");
    let t = Instant::now();
    let meter = crate::util::cpu::CpuMeter::start();
    let g = crate::generate::variant::build_variant(
        cfg,
        exec,
        seed,
        crate::generate::plan::Variant::WAug,
        &path,
        true,
        &mut crate::util::report::Discard,
    );
    let secs = t.elapsed().as_secs_f64();
    let (steal, own_cpu) = (meter.steal_share(), meter.own_seconds().unwrap_or(f64::NAN));
    let main_cpu = meter.thread_seconds().unwrap_or(f64::NAN);
    let _ = std::fs::remove_dir_all(&dir);
    let g = g?;
    Ok(TimedRun {
        secs,
        transitions: g.built.counts.transitions,
        exec: g.exec,
        steal,
        own_cpu,
        main_cpu,
        writer_cpu: g.built.counts.writer_thread_cpu_s.unwrap_or(f64::NAN),
    })
}

/// A steal share for a report line ("unknown" where the counters could not be read).
pub(crate) fn percent(share: f64) -> String {
    if share.is_finite() {
        format!("{:.1} %", 100.0 * share)
    } else {
        "an unknown share".into()
    }
}

/// A JSON number, or null for NaN (which JSON cannot hold).
pub(crate) fn finite(x: f64) -> serde_json::Value {
    if x.is_finite() {
        json!(x)
    } else {
        serde_json::Value::Null
    }
}
