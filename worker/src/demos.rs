//! Motion-planned demonstrations: keyframes for the cube-lifting task, the trajectory optimizer
//! of [`crate::planner`], and execution in physics with a tracking controller.
//!
//! The executed states, not the plan, are the demonstration. The timing (docs/protocol.md): the
//! approach spans steps 0–`t_pregrasp` (passing the pre-grasp pose with speed, not stopping) and
//! the gripper reaches the grasp pose at `t_grasp`, where the plan ends. What follows is the
//! [`GraspLaw`], a function of the observation rather than of the clock: close (a constant
//! "close" command; the observed `gripper_target` tells the closing steps apart), and lift as
//! soon as the fingers hold the cube, at a speed set by the height (moving from the first step).
//! The velocity field uses the same law, so demonstrations and recoveries agree wherever they
//! meet.

use crate::math::{closest_quarter_turn, wrap_pi};
use crate::planner::{self, Obstacle, PlanError, Problem, Solution, Sphere, Waypoint};
use crate::scripted::grasp_height;
use crate::sim::{CubeLiftEnv, InitialState};
use std::time::Instant;
use vfaug_protocol::episodes::{Episode, EpisodeId, FailReason, InitArray, Source};
use vfaug_protocol::{Action, Config, Domain, Observation, Rng, TaskConfig};

/// The gripper's collision model in the end-effector frame, fingers fully open: a chain of
/// spheres along each finger and a row along the palm.
pub fn gripper_spheres(task: &TaskConfig) -> Vec<Sphere> {
    let g = &task.gripper;
    let (t, w, len) = (
        g.finger_size[0] as f64,
        g.finger_size[1] as f64,
        g.finger_size[2] as f64,
    );
    let r = 0.5 * t.max(w);
    let x = 0.5 * g.max_opening as f64 + 0.5 * t;
    let tip = -(g.tip_below_ee as f64);
    let n = ((len - 2.0 * r) / r).ceil().max(1.0) as usize;
    let mut out = Vec::new();
    for side in [-1.0, 1.0] {
        for k in 0..=n {
            let z = tip + r + (len - 2.0 * r) * k as f64 / n as f64;
            out.push(Sphere {
                center: [side * x, 0.0, z],
                radius: r,
            });
        }
    }
    let (px, py, pz) = (
        g.palm_size[0] as f64,
        g.palm_size[1] as f64,
        g.palm_size[2] as f64,
    );
    let pr = 0.5 * py.max(pz);
    let palm_z = tip + len + 0.5 * pz;
    let m = ((px - 2.0 * pr) / (2.0 * pr)).ceil().max(1.0) as usize;
    for k in 0..=m {
        let xk = -0.5 * px + pr + (px - 2.0 * pr) * k as f64 / m as f64;
        out.push(Sphere {
            center: [xk, 0.0, palm_z],
            radius: pr,
        });
    }
    out
}

/// The grasp keyframes of one demonstration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keyframes {
    /// Pre-grasp pose above the cube.
    pub pregrasp: Waypoint,
    /// Grasp pose (the end of the plan, reached at `t_grasp`).
    pub grasp: Waypoint,
    /// Lift pose (the top of the lift).
    pub lift: Waypoint,
}

/// What happens from the grasp pose on, for demonstrations and the velocity field alike: close,
/// and lift once the cube is held. Every decision reads the observation only, so the same
/// observation always gets the same action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspLaw {
    cube_size: f32,
    squeeze: f32,
    grasp_z: f32,
    lift_z: f32,
    v_max: f32,
    v_start: f32,
    capture_tol: f32,
    capture_yaw: f32,
    /// The spring toward the grasp pose while closing: α·dt, saturation, speed cap.
    k: f32,
    max_attraction: f32,
    max_step: f32,
    max_yaw_step: f32,
}

impl GraspLaw {
    /// The law of a configuration.
    pub fn new(cfg: &Config) -> Self {
        let p = &cfg.planner;
        let grasp_z = grasp_height(&cfg.task);
        let v_max = cfg.task.workspace.max_step * p.speed_fraction;
        Self {
            cube_size: cfg.task.cube.size,
            squeeze: p.squeeze,
            grasp_z,
            lift_z: (grasp_z + p.lift_above).min(cfg.task.workspace.max[2]),
            v_max,
            v_start: v_max * p.lift_start_fraction,
            capture_tol: cfg.field.capture_tol,
            capture_yaw: cfg.field.capture_yaw_deg.to_radians(),
            k: cfg.field.alpha * cfg.task.control_dt(),
            max_attraction: cfg.field.max_attraction,
            max_step: cfg.task.workspace.max_step * cfg.field.speed_fraction,
            max_yaw_step: cfg.task.workspace.max_yaw_step_deg.to_radians(),
        }
    }

    /// The grasp height (end effector).
    pub fn grasp_z(&self) -> f32 {
        self.grasp_z
    }

    /// The end effector at `x` (position, yaw) is close enough to the grasp pose `grasp` to
    /// close: within `field.capture_tol` and `field.capture_yaw_deg`, half as much again once
    /// the gripper is closing (so a closing does not flicker on the boundary).
    pub fn captured(&self, x: [f32; 4], grasp: [f32; 4], closing: bool) -> bool {
        let slack = if closing { 1.5 } else { 1.0 };
        let d = [x[0] - grasp[0], x[1] - grasp[1], x[2] - grasp[2]];
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() <= slack * self.capture_tol
            && wrap_pi(x[3] - grasp[3]).abs() <= slack * self.capture_yaw
    }

    /// The end-effector height of the lift pose.
    pub fn lift_z(&self) -> f32 {
        self.lift_z
    }

    /// The cube is between the jaws (within half an edge of the grasp axis, at the fingers'
    /// height) and the fingers rest on it while the motors squeeze past its width.
    pub fn cube_between_jaws(&self, o: &Observation) -> bool {
        let half = 0.5 * self.cube_size;
        let r = o.cube_rel_ee;
        (r[0] * r[0] + r[1] * r[1]).sqrt() <= half && r[2].abs() <= half
    }

    /// The grasp is made: the cube between the jaws, the fingers on its faces and the motors
    /// commanded `squeeze` inside its width.
    pub fn held(&self, o: &Observation) -> bool {
        self.cube_between_jaws(o)
            && o.gripper_opening <= self.cube_size + 0.004
            && o.gripper_opening >= 0.5 * self.cube_size
            && o.gripper_target <= self.cube_size - self.squeeze
    }

    /// The field's spring: −α·dt·(x − target), saturated at `field.max_attraction`, plus
    /// `feed` (a reference velocity), capped at the speed limits; (Δposition, Δyaw).
    pub fn spring(&self, x: [f32; 4], target: [f32; 4], feed: [f32; 4]) -> ([f32; 3], f32) {
        let norm = |v: [f32; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let mut att = [
            -self.k * (x[0] - target[0]),
            -self.k * (x[1] - target[1]),
            -self.k * (x[2] - target[2]),
        ];
        let n_att = norm(att);
        if n_att > self.max_attraction {
            att.iter_mut()
                .for_each(|v| *v *= self.max_attraction / n_att);
        }
        let mut v = [feed[0] + att[0], feed[1] + att[1], feed[2] + att[2]];
        let nv = norm(v);
        if nv > self.max_step {
            v.iter_mut().for_each(|c| *c *= self.max_step / nv);
        }
        let vyaw = (feed[3] - self.k * wrap_pi(x[3] - target[3]))
            .clamp(-self.max_yaw_step, self.max_yaw_step);
        (v, vyaw)
    }

    /// Closing near the grasp pose: close, with the field's spring taking the end effector the
    /// rest of the way to `grasp`.
    pub fn close(&self, x: [f32; 4], grasp: [f32; 4]) -> Action {
        let (delta_pos, delta_yaw) = self.spring(x, grasp, [0.0; 4]);
        Action {
            delta_pos,
            delta_yaw,
            grip: 1.0,
        }
    }

    /// Lifting a held cube: straight up, at `v_start` at the grasp height, full speed 2 cm
    /// higher, slowing down (30 % of the remaining height a step) before the lift pose.
    pub fn lift(&self, o: &Observation) -> Action {
        let z = o.ee_pos[2];
        let ramp = ((z - self.grasp_z) / 0.02).clamp(0.0, 1.0);
        let v = (self.v_start + (self.v_max - self.v_start) * ramp)
            .min(0.3 * (self.lift_z - z))
            .max(0.0);
        Action {
            delta_pos: [0.0, 0.0, v],
            delta_yaw: 0.0,
            grip: 1.0,
        }
    }

    /// The lift pose is reached (within 1 mm).
    pub fn at_top(&self, o: &Observation) -> bool {
        o.ee_pos[2] >= self.lift_z - 0.001
    }
}

/// Keyframes for a cube at `cube_xy`, `cube_yaw`, approached from a start yaw.
pub fn keyframes(cfg: &Config, cube_xy: [f32; 2], cube_yaw: f32, start_yaw: f32) -> Keyframes {
    let p = &cfg.planner;
    let yaw = closest_quarter_turn(cube_yaw, start_yaw) as f64;
    let (x, y) = (cube_xy[0] as f64, cube_xy[1] as f64);
    let z = grasp_height(&cfg.task) as f64;
    Keyframes {
        pregrasp: [x, y, z + p.pregrasp_above as f64, yaw],
        grasp: [x, y, z, yaw],
        lift: [x, y, z + p.lift_above as f64, yaw],
    }
}

/// The optimization problem of a grasp demonstration from `start`.
pub fn grasp_problem(
    cfg: &Config,
    start: Waypoint,
    cube_xy: [f32; 2],
    cube_yaw: f32,
) -> (Problem, Keyframes) {
    let p = &cfg.planner;
    let t = &cfg.task;
    let k = keyframes(cfg, cube_xy, cube_yaw, start[3] as f32);
    // The plan ends at the grasp pose, reached at rest (fixed for two more steps: zero velocity
    // and acceleration on arrival); closing and lifting follow the GraspLaw.
    let end = p.t_grasp as usize + 2;
    let mut fixed = vec![
        (0, start, "start".to_string()),
        (p.t_pregrasp as usize, k.pregrasp, "pre-grasp".to_string()),
    ];
    for s in p.t_grasp as usize..=end {
        fixed.push((s, k.grasp, "grasp".to_string()));
    }
    let w = &t.workspace;
    let ylim = w.yaw_limit_deg.to_radians() as f64;
    let half = 0.5 * t.cube.size as f64;
    let mut obstacles = vec![Obstacle {
        name: "the cube".into(),
        center: [cube_xy[0] as f64, cube_xy[1] as f64, half],
        half: [half; 3],
        yaw: cube_yaw as f64,
        // The fingers straddle the cube at the grasp pose; before it they must stay clear.
        active: (0, p.t_grasp as usize),
    }];
    for (i, o) in t.obstacles.iter().enumerate() {
        obstacles.push(Obstacle {
            name: format!("task.obstacles[{i}]"),
            center: o.center.map(f64::from),
            half: o.half_extents.map(f64::from),
            yaw: 0.0,
            active: (0, end + 1),
        });
    }
    let f = p.speed_fraction as f64;
    let problem = Problem {
        horizon: end,
        fixed,
        w_acc: p.w_acc,
        w_vel: p.w_vel,
        w_jerk: p.w_jerk,
        yaw_scale: p.yaw_scale,
        bounds: Some((
            [w.min[0] as f64, w.min[1] as f64, w.min[2] as f64, -ylim],
            [w.max[0] as f64, w.max[1] as f64, w.max[2] as f64, ylim],
        )),
        max_step: Some((
            w.max_step as f64 * f,
            (w.max_yaw_step_deg as f64).to_radians() * f,
        )),
        table_z: Some(0.0),
        spheres: gripper_spheres(t),
        obstacles,
        margin: p.margin as f64,
        rounds: p.penalty_rounds,
        gn_iterations: p.gn_iterations,
    };
    (problem, k)
}

/// Plans a grasp demonstration.
pub fn plan_grasp(
    cfg: &Config,
    start: Waypoint,
    cube_xy: [f32; 2],
    cube_yaw: f32,
) -> Result<(Solution, Keyframes), PlanError> {
    let (problem, k) = grasp_problem(cfg, start, cube_xy, cube_yaw);
    planner::solve(&problem).map(|s| (s, k))
}

/// The outcome of one demonstration attempt.
#[derive(Debug, Clone)]
pub struct DemoOutcome {
    /// The executed demonstration (also for failed executions), or why planning failed.
    pub result: Result<Episode, PlanError>,
    /// Wall time spent planning (ms); not part of the deterministic output.
    pub plan_ms: f64,
    /// Gauss-Newton iterations.
    pub iterations: u32,
}

impl DemoOutcome {
    /// Why this demo is not kept, if it is not.
    pub fn failure(&self) -> Option<FailReason> {
        match &self.result {
            Err(_) => Some(FailReason::Plan),
            Ok(d) if !d.success => Some(FailReason::Execution),
            Ok(_) => None,
        }
    }
}

/// The initial state of demo `id`: cube from the configured area; the end effector at home, or
/// (random start) uniform in the workspace, clear of the cube and table by the planner margin.
pub fn demo_initial_state(cfg: &Config, seed: u64, id: u64, random_start: bool) -> InitialState {
    let t = &cfg.task;
    let mut rng = Rng::for_item(seed, Domain::Demo, &[id, random_start as u64]);
    let mut init = InitialState::sample_home(t, &mut rng);
    if random_start {
        let w = &t.workspace;
        let (problem, _) = grasp_problem(cfg, [0.0; 4], init.cube_xy, init.cube_yaw);
        for _ in 0..1000 {
            let pos = [
                rng.uniform(w.min[0], w.max[0]),
                rng.uniform(w.min[1], w.max[1]),
                rng.uniform(w.min[2], w.max[2]),
            ];
            let yaw = rng.around(0.0, t.cube.yaw_range_deg.to_radians());
            let x = [pos[0] as f64, pos[1] as f64, pos[2] as f64, yaw as f64];
            if planner::clearance_at(&problem, &x, 0).0 >= problem.margin {
                init.ee_pos = pos;
                init.ee_yaw = yaw;
                break;
            }
        }
    }
    init
}

/// Flattens an initial state for the demo file.
pub fn init_array(init: &InitialState) -> InitArray {
    [
        init.ee_pos[0],
        init.ee_pos[1],
        init.ee_pos[2],
        init.ee_yaw,
        init.opening,
        init.cube_xy[0],
        init.cube_xy[1],
        init.cube_yaw,
    ]
}

/// Plans and executes demo `id` of the run `seed`.
pub fn generate_demo(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    seed: u64,
    id: u64,
    random_start: bool,
) -> DemoOutcome {
    generate_demo_watched(cfg, env, seed, id, random_start, &mut |_, _| {})
}

/// [`generate_demo`], with [`execute_watched`]'s hook.
pub fn generate_demo_watched(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    seed: u64,
    id: u64,
    random_start: bool,
    before_step: &mut dyn FnMut(usize, &CubeLiftEnv),
) -> DemoOutcome {
    let init = demo_initial_state(cfg, seed, id, random_start);
    let start = init.start_waypoint();
    let t0 = Instant::now();
    let planned = plan_grasp(cfg, start, init.cube_xy, init.cube_yaw);
    let plan_ms = t0.elapsed().as_secs_f64() * 1e3;
    match planned {
        Err(e) => DemoOutcome {
            result: Err(e),
            plan_ms,
            iterations: 0,
        },
        Ok((sol, _)) => {
            let rec = execute_watched(
                cfg,
                env,
                &init,
                &sol.waypoints,
                demo_episode_id(id, random_start),
                before_step,
            );
            DemoOutcome {
                result: Ok(rec),
                plan_ms,
                iterations: sol.iterations,
            }
        }
    }
}

/// The episode id of demo `id`: source `Demo` from the home pose, `Rnd` from a random start.
pub fn demo_episode_id(id: u64, random_start: bool) -> EpisodeId {
    EpisodeId {
        source: if random_start {
            Source::Rnd
        } else {
            Source::Demo
        },
        demo_id: id,
        k: 0,
    }
}

/// Control steps the gripper may close at the grasp pose before the demonstration counts as
/// failed (closing takes about 5).
const CLOSE_STEPS_MAX: u32 = 20;

/// Executes planned waypoints in physics with a tracking controller until the end effector is
/// captured by the grasp pose (the plan's pose at `t_grasp`; a few steps before it), then the
/// [`GraspLaw`] — close, lift once held — until the lifted cube has been held at the lift pose
/// for `hold_steps`; records what happened.
pub fn execute(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    init: &InitialState,
    waypoints: &[Waypoint],
    id: EpisodeId,
) -> Episode {
    execute_watched(cfg, env, init, waypoints, id, &mut |_, _| {})
}

/// [`execute`], calling `before_step(t, env)` before each action t is applied (the world a
/// replay of the first t actions reaches: where [`crate::starts`] snapshots it).
pub fn execute_watched(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    init: &InitialState,
    waypoints: &[Waypoint],
    id: EpisodeId,
    before_step: &mut dyn FnMut(usize, &CubeLiftEnv),
) -> Episode {
    let mut obs = env.reset(init);
    let approach = (cfg.planner.t_grasp as usize).min(waypoints.len().saturating_sub(1));
    let grasp = waypoints
        .get(approach)
        .map_or([0.0; 4], |w| w.map(|c| c as f32));
    let law = GraspLaw::new(cfg);
    let pose = |env: &CubeLiftEnv| {
        let e = env.ee_pos();
        [e.x, e.y, e.z, env.ee_yaw()]
    };
    let horizon = cfg.task.horizon as usize;
    let mut rec = Episode {
        id,
        success: false,
        init: init_array(init),
        obs: Vec::with_capacity(horizon),
        actions: Vec::with_capacity(horizon),
    };
    for next in waypoints.iter().skip(1).take(approach) {
        if law.captured(pose(env), grasp, false) {
            break;
        }
        let a = track(env, next, -1.0);
        before_step(rec.actions.len(), env);
        rec.obs.push(obs.to_array());
        rec.actions.push(a.to_array());
        obs = env.step(&a);
    }
    let (mut closing, mut held_at_top) = (0, 0);
    while rec.actions.len() < horizon {
        let a = if law.held(&obs) {
            law.lift(&obs)
        } else {
            closing += 1;
            if closing > CLOSE_STEPS_MAX {
                break;
            }
            law.close(pose(env), grasp)
        };
        before_step(rec.actions.len(), env);
        rec.obs.push(obs.to_array());
        rec.actions.push(a.to_array());
        obs = env.step(&a);
        if law.held(&obs) && law.at_top(&obs) && env.success() {
            held_at_top += 1;
            if held_at_top >= cfg.planner.hold_steps.max(1) {
                break;
            }
        }
    }
    rec.success = env.success();
    rec
}

/// The tracking controller: the action that moves the end effector to the next waypoint.
pub fn track(env: &CubeLiftEnv, next: &Waypoint, grip: f32) -> Action {
    let ee = env.ee_pos();
    Action {
        delta_pos: [
            next[0] as f32 - ee.x,
            next[1] as f32 - ee.y,
            next[2] as f32 - ee.z,
        ],
        delta_yaw: next[3] as f32 - env.ee_yaw(),
        grip,
    }
}

/// How far below the full opening the gripper counts as closing (m).
pub fn gripper_open_tol() -> f32 {
    0.003
}

/// Plans and executes a demonstration from a given initial state; `None` when it fails.
pub fn generate_demo_from(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    init: &InitialState,
) -> Option<Episode> {
    let start = init.start_waypoint();
    let (sol, _) = plan_grasp(cfg, start, init.cube_xy, init.cube_yaw).ok()?;
    let ep = execute(cfg, env, init, &sol.waypoints, demo_episode_id(0, false));
    ep.success.then_some(ep)
}
