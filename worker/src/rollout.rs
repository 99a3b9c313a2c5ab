//! Perturbed starts around a demonstration and velocity-field rollouts from them (Algorithm 1).
//!
//! Rollout (demo, k) draws everything from `Rng::for_item(seed, Rollout, [demo id, k])`, so the
//! data never depends on which worker ran it, or when. Two kinds of start:
//!
//! * **around** τ: a phase j before the grasp; the demo's world state at j restored from the
//!   snapshot the demonstration saved there ([`crate::starts`]), or by deterministic replay of
//!   its actions where there is none (the same bits either way); the end effector then
//!   displaced by a random offset (radius and yaw ranges from the config), clear of the cube and
//!   table;
//! * **uniform**: the demo's initial world, the end effector uniform in the workspace (clear of
//!   the cube and table), the phase found by a global search;
//! * **object** (`field.strategy = "object"`): the demo's world at a step j up to the lift
//!   start — the gripper open, closing or closed — with the *cube* re-placed (a fresh pose clear
//!   of the gripper, as the evaluation does); the field, a function of the observation, reopens a
//!   closing gripper, rises and goes after the cube.

use crate::demos::gripper_spheres;
use crate::eval::replacement_pose;
use crate::field::VelocityField;
use crate::planner::{self, Obstacle, Problem};
use crate::sim::{CubeLiftEnv, InitialState};
use crate::starts::Starts;
use vfaug_protocol::episodes::{Episode, EpisodeId, Source};
use vfaug_protocol::{Config, Domain, Rng, Strategy};

/// How a rollout's start was drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartKind {
    /// Displaced around the demonstration at a phase before the grasp.
    Around,
    /// Uniform in the workspace.
    Uniform,
    /// The cube re-placed at a demonstration step.
    Object,
}

/// A perturbed start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerturbedStart {
    /// How it was drawn.
    pub kind: StartKind,
    /// The demonstration step whose world state it starts from.
    pub demo_step: u32,
    /// End-effector position (m).
    pub ee_pos: [f32; 3],
    /// End-effector yaw (rad).
    pub ee_yaw: f32,
}

/// One rollout's result.
#[derive(Debug, Clone)]
pub struct Rollout {
    /// The recorded episode (kept in the dataset only if it succeeded).
    pub episode: Episode,
    /// Its start.
    pub start: PerturbedStart,
    /// Distance to the reference at each step (m, position + scaled yaw).
    pub distance: Vec<f32>,
}

/// The demo's initial state, as recorded in the demo file.
pub fn demo_init(demo: &Episode) -> InitialState {
    let a = demo.init;
    InitialState {
        ee_pos: [a[0], a[1], a[2]],
        ee_yaw: a[3],
        opening: a[4],
        cube_xy: [a[5], a[6]],
        cube_yaw: a[7],
    }
}

/// Restores the demonstration's world state at step `j` by replaying its actions.
pub fn replay_to(env: &mut CubeLiftEnv, demo: &Episode, j: usize) {
    env.reset(&demo_init(demo));
    for a in demo.actions.iter().take(j) {
        env.step(&vfaug_protocol::Action::from_array(a));
    }
}

/// Gripper clearance from the cube (at its current pose) and the table, for a teleport.
fn clear_at(cfg: &Config, env: &CubeLiftEnv, pos: [f32; 3], yaw: f32) -> bool {
    let cube = env.cube_pose().translation;
    clear_of(cfg, pos, yaw, [cube.x, cube.y, cube.z], env.cube_yaw())
}

/// Whether the gripper (its planner's sphere model, fingers open, which covers any opening) at
/// `pos`, `yaw` keeps the planner's margin from the table, the configured obstacles and a cube
/// centred at `cube` with yaw `cube_yaw`: a start state without interpenetration.
pub fn clear_of(cfg: &Config, pos: [f32; 3], yaw: f32, cube: [f32; 3], cube_yaw: f32) -> bool {
    let t = &cfg.task;
    let half = 0.5 * t.cube.size as f64;
    let mut obstacles = vec![Obstacle {
        name: "the cube".into(),
        center: cube.map(f64::from),
        half: [half; 3],
        yaw: cube_yaw as f64,
        active: (0, 1),
    }];
    for o in &t.obstacles {
        obstacles.push(Obstacle {
            name: String::new(),
            center: o.center.map(f64::from),
            half: o.half_extents.map(f64::from),
            yaw: 0.0,
            active: (0, 1),
        });
    }
    let probe = Problem {
        horizon: 1,
        fixed: Vec::new(),
        w_acc: 1.0,
        w_vel: 0.0,
        w_jerk: 0.0,
        yaw_scale: 1.0,
        bounds: None,
        max_step: None,
        table_z: Some(0.0),
        spheres: gripper_spheres(t),
        obstacles,
        margin: cfg.planner.margin as f64,
        rounds: 1,
        gn_iterations: 1,
    };
    let x = [pos[0] as f64, pos[1] as f64, pos[2] as f64, yaw as f64];
    planner::clearance_at(&probe, &x, 0).0 >= probe.margin
}

/// A unit vector uniform on the sphere.
pub fn unit_vector(rng: &mut Rng) -> [f32; 3] {
    loop {
        let v = [
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
        ];
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if n > 1e-3 && n <= 1.0 {
            return [v[0] / n, v[1] / n, v[2] / n];
        }
    }
}

/// The first draws of a rollout's stream: how its start is drawn and the demonstration step it
/// starts from (`j_lift`: the demonstration's lift step, used by the object strategy only).
fn draw_phase(cfg: &Config, j_lift: impl FnOnce() -> u32, rng: &mut Rng) -> (StartKind, u32) {
    let f = &cfg.field;
    if f.strategy == Strategy::Object {
        let lift = j_lift();
        let latest = if f.object_latest == 0 {
            lift
        } else {
            f.object_latest.min(lift)
        };
        // The extra draw only where a share is set: a share of 0 keeps the uniform draw's streams.
        let late = f.object_late_share > 0.0 && rng.unit() < f.object_late_share as f64;
        let lo = if late {
            latest.saturating_sub(vfaug_protocol::config::OBJECT_LATE_WINDOW)
        } else {
            0
        };
        let j = lo + rng.up_to(latest - lo);
        return (StartKind::Object, j);
    }
    let draw = rng.unit();
    if f.strategy == Strategy::Uniform || draw < f.uniform_share as f64 {
        return (StartKind::Uniform, 0);
    }
    let latest = cfg.planner.t_grasp.saturating_sub(f.phase_before_grasp);
    let j = rng.up_to(latest);
    (StartKind::Around, j)
}

/// The demonstration step rollout (demo, k) starts from, known before it runs (the start store
/// saves the demonstration's world there: [`crate::starts`]).
pub fn start_step(cfg: &Config, demo: &Episode, seed: u64, k: u32) -> u32 {
    start_step_of(cfg, demo.id.demo_id, seed, k, || lift_step(demo))
}

/// The demonstration's lift step, as its field's reference has it, without building the field.
pub fn lift_step(demo: &Episode) -> u32 {
    crate::field::Reference::from_episode(demo).j_lift() as u32
}

/// [`start_step`] of demonstration `demo_id` before it has run: `j_lift` is called (by the
/// object strategy) for the lift step.
pub fn start_step_of(
    cfg: &Config,
    demo_id: u64,
    seed: u64,
    k: u32,
    j_lift: impl FnOnce() -> u32,
) -> u32 {
    let mut rng = Rng::for_item(seed, Domain::Rollout, &[demo_id, k as u64]);
    draw_phase(cfg, j_lift, &mut rng).1
}

/// Draws the start of rollout (demo, k), puts the environment there (by replay) and returns it.
pub fn perturbed_start(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    field: &VelocityField,
    demo: &Episode,
    rng: &mut Rng,
) -> PerturbedStart {
    perturbed_start_from(cfg, env, &mut Starts::none(), field, demo, rng)
}

/// [`perturbed_start`], reaching the demonstration's state from `starts` where it holds it.
pub fn perturbed_start_from(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    starts: &mut Starts,
    field: &VelocityField,
    demo: &Episode,
    rng: &mut Rng,
) -> PerturbedStart {
    let f = &cfg.field;
    let w = &cfg.task.workspace;
    let (kind, j) = draw_phase(cfg, || field.reference().j_lift() as u32, rng);
    starts.restore(cfg, env, demo, j as usize);
    if kind == StartKind::Object {
        let (xy, yaw) = replacement_pose(cfg, env, rng, None, None);
        env.teleport_cube(xy, yaw);
        return PerturbedStart {
            kind: StartKind::Object,
            demo_step: j,
            ee_pos: env.ee_pos().to_array(),
            ee_yaw: env.ee_yaw(),
        };
    }
    let ylim = w.yaw_limit_deg.to_radians();
    if kind == StartKind::Uniform {
        let mut start = None;
        for _ in 0..1000 {
            let pos = [
                rng.uniform(w.min[0], w.max[0]),
                rng.uniform(w.min[1], w.max[1]),
                rng.uniform(w.min[2], w.max[2]),
            ];
            let yaw = rng.around(0.0, cfg.task.cube.yaw_range_deg.to_radians());
            if clear_at(cfg, env, pos, yaw) {
                start = Some((pos, yaw));
                break;
            }
        }
        let (pos, yaw) = start.unwrap_or((w.home, w.home_yaw_deg.to_radians()));
        env.teleport_ee(pos, yaw);
        return PerturbedStart {
            kind: StartKind::Uniform,
            demo_step: 0,
            ee_pos: pos,
            ee_yaw: yaw,
        };
    }
    let base = env.ee_pos();
    let base_yaw = env.ee_yaw();
    let mut chosen = None;
    for _ in 0..1000 {
        let r = rng.uniform(f.radius[0], f.radius[1]);
        let u = unit_vector(rng);
        let pos = [
            (base.x + r * u[0]).clamp(w.min[0], w.max[0]),
            (base.y + r * u[1]).clamp(w.min[1], w.max[1]),
            (base.z + r * u[2]).clamp(w.min[2], w.max[2]),
        ];
        let yaw = (base_yaw + rng.around(0.0, f.yaw_perturb_deg.to_radians())).clamp(-ylim, ylim);
        if clear_at(cfg, env, pos, yaw) {
            chosen = Some((pos, yaw));
            break;
        }
    }
    let (pos, yaw) = chosen.unwrap_or((base.to_array(), base_yaw));
    env.teleport_ee(pos, yaw);
    PerturbedStart {
        kind: StartKind::Around,
        demo_step: j,
        ee_pos: pos,
        ee_yaw: yaw,
    }
}

/// Runs rollout k around `demo`: perturbed start, then the field until the lifted cube has been
/// held for `field.hold_steps` or `field.max_steps`.
pub fn rollout(cfg: &Config, env: &mut CubeLiftEnv, demo: &Episode, seed: u64, k: u32) -> Rollout {
    rollout_from(cfg, env, &mut Starts::none(), demo, seed, k)
}

/// [`rollout`], its start reached from `starts` where it holds it (the same episode).
pub fn rollout_from(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    starts: &mut Starts,
    demo: &Episode,
    seed: u64,
    k: u32,
) -> Rollout {
    let mut rng = Rng::for_item(seed, Domain::Rollout, &[demo.id.demo_id, k as u64]);
    let field = VelocityField::new(demo, cfg);
    let start = perturbed_start_from(cfg, env, starts, &field, demo, &mut rng);
    let cube = env.cube_pose();
    let id = EpisodeId {
        source: Source::Field,
        demo_id: demo.id.demo_id,
        k,
    };
    let mut ep = Episode {
        id,
        success: false,
        init: [
            start.ee_pos[0],
            start.ee_pos[1],
            start.ee_pos[2],
            start.ee_yaw,
            env.opening(),
            cube.translation.x,
            cube.translation.y,
            env.cube_yaw(),
        ],
        obs: Vec::new(),
        actions: Vec::new(),
    };
    let mut distance = Vec::new();
    let mut obs = env.observe();
    let mut held = 0;
    for _ in 0..cfg.field.max_steps {
        let c = field.act(&obs);
        ep.obs.push(obs.to_array());
        ep.actions.push(c.action.to_array());
        distance.push(c.distance);
        obs = env.step(&c.action);
        if env.success() {
            held += 1;
            if held >= cfg.field.hold_steps.max(1) {
                break;
            }
        }
    }
    ep.success = env.success();
    Rollout {
        episode: ep,
        start,
        distance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `field.object_late_share`: that share of the object strategy's steps comes from the
    /// window before the latest step; with a share of 0 the steps are the uniform draws they were.
    #[test]
    fn late_share_draws_from_the_window_before_the_lift() {
        let mut cfg = Config::default();
        cfg.field.strategy = Strategy::Object;
        cfg.field.object_late_share = 0.0;
        let steps = |cfg: &Config| -> Vec<u32> {
            (0..400)
                .map(|k| start_step_of(cfg, 3, 9, k, || 76))
                .collect()
        };
        let uniform = steps(&cfg);
        for (k, &j) in uniform.iter().enumerate() {
            let mut rng = Rng::for_item(9, Domain::Rollout, &[3, k as u64]);
            assert_eq!(
                j,
                ((rng.unit() * 77.0) as u32).min(76),
                "the uniform stream"
            );
        }
        let low = vfaug_protocol::config::OBJECT_LATE_WINDOW;
        let early = |v: &[u32]| v.iter().filter(|&&j| j < 76 - low).count();
        cfg.field.object_late_share = 1.0;
        assert_eq!(early(&steps(&cfg)), 0, "all from the window");
        cfg.field.object_late_share = 0.3;
        let some = early(&steps(&cfg)) as f64 / early(&uniform) as f64;
        assert!(
            (0.6..0.8).contains(&some),
            "about 70 % of the early starts stay: {some}"
        );
    }
}
