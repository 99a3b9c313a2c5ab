//! `vfaug bench`: performance as ratios measured in one run, reported as medians.
//!
//! `bench sim` times scripted episodes through [`CubeLiftEnv`] (controller, action clipping,
//! substep interpolation, observations, penetration queries) against a replay of the very same
//! episodes as bare `PhysicsPipeline::step` calls with the recorded palm and finger targets.
//! Both sides are measured alternately, so machine noise hits them alike. `bench plan` and
//! `bench field` are here too; `bench pool` is in [`scaling`], `bench generate` in [`main_job`],
//! and the main job they time (`timed_main_job`) here.

pub mod main_job;
pub mod render;
pub mod scaling;
pub mod train;

use crate::util::progress;
use rapier3d::math::Pose;
use serde_json::json;
use std::time::Instant;
use vfaug_protocol::{Domain, Rng, TaskConfig};
use vfaug_worker::{CubeLiftEnv, InitialState, ScriptedGrasp, ScriptedParams};

/// Options of `vfaug bench field`.
#[derive(Debug, Clone)]
pub struct BenchFieldOptions {
    /// Demonstrations (each gives one recorded rollout to replay).
    pub demos: u64,
    /// Measurements (the median is reported).
    pub repeats: u32,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// Options of `vfaug bench plan`.
#[derive(Debug, Clone)]
pub struct BenchPlanOptions {
    /// Demonstrations planned per start mode.
    pub count: u64,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// Options of `vfaug bench sim`.
#[derive(Debug, Clone)]
pub struct BenchSimOptions {
    /// Episodes per measurement.
    pub episodes: u64,
    /// Measurements of each side (the median is reported).
    pub repeats: u32,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// One recorded episode: its start and, per control step, the palm substep targets and the
/// finger-motor target.
pub(crate) struct Recorded {
    init: InitialState,
    steps: Vec<(Vec<Pose>, f32)>,
}

pub(crate) fn episode_inits(cfg: &TaskConfig, n: u64) -> Vec<InitialState> {
    (0..n)
        .map(|i| InitialState::sample_home(cfg, &mut Rng::for_item(0, Domain::Sim, &[i])))
        .collect()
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

fn run_bare(env: &mut CubeLiftEnv, recs: &[Recorded]) -> u64 {
    let mut steps = 0;
    for r in recs {
        env.reset(&r.init);
        for (poses, opening) in &r.steps {
            env.bare_control_step(poses, *opening);
            steps += 1;
        }
    }
    steps
}

/// The `vfaug bench sim` command.
pub fn sim(args: &BenchSimOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    let cfg = &args.run.cfg;
    crate::ensure!(
        args.episodes > 0 && args.repeats > 0,
        "--episodes and --repeats must be ≥ 1"
    );
    let inits = episode_inits(&cfg.task, args.episodes);
    let mut env = CubeLiftEnv::new(&cfg.task);
    let (_, recs) = run_env(&mut env, &inits, true);
    let pb = progress::bar(args.repeats as u64, "repeats", args.run.quiet);
    let (mut env_rates, mut bare_rates, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let meter = crate::util::cpu::CpuMeter::start();
    for _ in 0..args.repeats {
        let t = Instant::now();
        let (n_env, _) = run_env(&mut env, &inits, false);
        let env_rate = n_env as f64 / t.elapsed().as_secs_f64();
        let t = Instant::now();
        let n_bare = run_bare(&mut env, &recs);
        let bare_rate = n_bare as f64 / t.elapsed().as_secs_f64();
        env_rates.push(env_rate);
        bare_rates.push(bare_rate);
        ratios.push(env_rate / bare_rate);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let steal = meter.steal_share();
    let (env_m, bare_m, ratio_m) = (
        crate::util::stats::median(&env_rates),
        crate::util::stats::median(&bare_rates),
        crate::util::stats::median(&ratios),
    );
    let physics_step_us = 1e6 / (bare_m * cfg.task.substeps as f64);
    rep.line(format!(
        "bench sim: {} episodes × {} repeats; vfaug env {:.0} control steps/s, bare rapier {:.0} \
         control steps/s ({:.1} µs a physics step); ratio {:.3} (median); the hypervisor \
         kept {} of the CPU time asked for",
        args.episodes,
        args.repeats,
        env_m,
        bare_m,
        physics_step_us,
        ratio_m,
        percent(steal)
    ));
    rep.json(&json!({
        "bench": "sim",
        "episodes": args.episodes,
        "repeats": args.repeats,
        "env_control_steps_per_s": env_m,
        "bare_control_steps_per_s": bare_m,
        "physics_step_us": physics_step_us,
        "ratio": ratio_m,
        "steal_share": finite(steal),
    }));
    Ok(())
}

/// The `vfaug bench plan` command: planning time per demonstration, both start modes.
pub fn plan(
    args: &BenchPlanOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    use vfaug_worker::demos::{demo_initial_state, plan_grasp};
    let cfg = &args.run.cfg;
    crate::ensure_usage!(args.count > 0, "--count must be at least 1");
    let pb = progress::bar(2 * args.count, "plans", args.run.quiet);
    let mut report = serde_json::Map::new();
    for random_start in [false, true] {
        let mut ms = Vec::new();
        let mut iters = Vec::new();
        let mut failed = 0;
        for id in 0..args.count {
            let init = demo_initial_state(cfg, cfg.run.seed, id, random_start);
            let start = init.start_waypoint();
            let t = Instant::now();
            let r = plan_grasp(cfg, start, init.cube_xy, init.cube_yaw);
            ms.push(t.elapsed().as_secs_f64() * 1e3);
            match r {
                Ok((s, _)) => iters.push(s.iterations as f64),
                Err(_) => failed += 1,
            }
            pb.inc(1);
        }
        let mode = if random_start { "random" } else { "home" };
        let (med, p95) = (
            crate::util::stats::quantile(&ms, 0.5),
            crate::util::stats::quantile(&ms, 0.95),
        );
        let it = crate::util::stats::median(&iters);
        pb.println(format!(
            "bench plan ({mode} start): {} plans, median {med:.2} ms, p95 {p95:.2} ms, \
             median {it} Gauss-Newton iterations, {failed} infeasible",
            args.count
        ));
        report.insert(
            mode.to_string(),
            json!({"plan_ms_median": med, "plan_ms_p95": p95, "iterations_median": it, "infeasible": failed}),
        );
    }
    pb.finish_and_clear();
    rep.json(&serde_json::Value::Object(report));
    Ok(())
}

/// The `vfaug bench field` command: one field evaluation against one control step of physics.
///
/// Records one rollout around each demo (its observations and the palm/finger targets), then
/// alternately times (a) `VelocityField::act` over the recorded observations and (b) the same
/// control steps as bare `PhysicsPipeline::step` calls. Reports the median ratio per call.
pub fn field(
    args: &BenchFieldOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    use vfaug_protocol::Observation;
    use vfaug_worker::demos::generate_demo;
    use vfaug_worker::field::VelocityField;
    use vfaug_worker::rollout::rollout;
    let cfg = &args.run.cfg;
    crate::ensure!(
        args.demos > 0 && args.repeats > 0,
        "--demos and --repeats must be ≥ 1"
    );
    let mut env = CubeLiftEnv::new(&cfg.task);
    let mut cases = Vec::new();
    for id in 0..args.demos {
        let Ok(d) = generate_demo(cfg, &mut env, cfg.run.seed, id, false).result else {
            continue;
        };
        let r = rollout(cfg, &mut env, &d, cfg.run.seed, 0);
        // Record the rollout's physics targets by replaying its actions.
        env.reset(&vfaug_worker::rollout::demo_init(&d));
        let start = r.start;
        vfaug_worker::rollout::replay_to(&mut env, &d, start.demo_step as usize);
        env.teleport_ee(start.ee_pos, start.ee_yaw);
        let snap = env.snapshot();
        let mut targets = Vec::new();
        for a in &r.episode.actions {
            let before = env.palm_pose();
            env.step(&vfaug_protocol::Action::from_array(a));
            targets.push((
                env.substep_poses(before, env.palm_pose()),
                env.opening_target(),
            ));
        }
        let obs: Vec<Observation> = r.episode.obs.iter().map(Observation::from_array).collect();
        cases.push((d, obs, snap, targets, start.demo_step));
    }
    crate::ensure!(!cases.is_empty(), "no demonstration could be planned");
    let pb = progress::bar(args.repeats as u64, "repeats", args.run.quiet);
    let (mut field_ns, mut step_ns, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..args.repeats {
        let (mut calls, mut steps) = (0u64, 0u64);
        let t = Instant::now();
        for (d, obs, _, _, _) in &cases {
            let f = VelocityField::new(d, cfg);
            for o in obs {
                std::hint::black_box(f.act(o));
                calls += 1;
            }
        }
        let per_call = t.elapsed().as_secs_f64() * 1e9 / calls as f64;
        let t = Instant::now();
        for (_, _, snap, targets, _) in &cases {
            env.restore(snap);
            for (poses, opening) in targets {
                env.bare_control_step(poses, *opening);
                steps += 1;
            }
        }
        let per_step = t.elapsed().as_secs_f64() * 1e9 / steps as f64;
        field_ns.push(per_call);
        step_ns.push(per_step);
        ratios.push(per_call / per_step);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let (f_m, s_m, r_m) = (
        crate::util::stats::median(&field_ns),
        crate::util::stats::median(&step_ns),
        crate::util::stats::median(&ratios),
    );
    rep.line(format!(
        "bench field: {} rollouts × {} repeats; field {:.2} µs a call, physics {:.1} µs a control \
         step; field / physics = {:.2} % (median)",
        cases.len(),
        args.repeats,
        f_m / 1e3,
        s_m / 1e3,
        100.0 * r_m
    ));
    rep.json(&json!({
        "bench": "field",
        "field_us_per_call": f_m / 1e3,
        "physics_us_per_control_step": s_m / 1e3,
        "ratio": r_m,
    }));
    Ok(())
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
