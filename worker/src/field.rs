//! The corrective velocity field ẋ = −α∇d(x) + ḟ(s) around one demonstration (Eq. 2), as a
//! function of the observation alone.
//!
//! **State.** The field keeps no state between steps: its action is a function of the current
//! observation (and of the demonstration it was built around), so the same observation always
//! gets the same label — which is what a policy, trained on those labels, can learn, and what
//! makes on-policy (DAgger) labels consistent. Everything that used to be state is read from the
//! observation instead: the phase by a global projection, the anchor from the cube's pose, the
//! gripper's progress from `gripper_opening` and `gripper_target`, the grasp from where the cube
//! is relative to the jaws.
//!
//! **Reference.** τ is the *approach* of the executed demonstration — its states x_j
//! (end-effector position and yaw) from the start to the grasp pose, and their velocities
//! ḟ_j = x_{j+1} − x_j — expressed in the frame of the cube at the demonstration's start. What
//! follows the grasp pose is the [`GraspLaw`] the demonstrations use too (close; lift once the
//! cube is held), so field and demonstrations agree on every state of the demonstration.
//!
//! **Anchor.** Every step, τ is re-anchored to the cube's current pose: translated to the cube
//! and turned by the cube's yaw modulo a quarter turn (its symmetry), the quarter turn chosen so
//! the grasp yaw is the one closest to the gripper's current yaw (inside the yaw limits). The
//! anchor is never frozen while the cube is not held; once held, the lift needs no anchor.
//!
//! **Modes**, decided from the observation in this order:
//! 1. *lift* — the cube is held (between the jaws, fingers on it, motors squeezing): the lift
//!    law of [`GraspLaw`].
//! 2. *close* — the end effector is within the capture tolerance of the anchored grasp pose
//!    (`capture_tol`, `capture_yaw_deg`; 1.5× once the gripper is already closing, so the
//!    closing does not flicker): close, with the spring toward the grasp pose.
//! 3. *approach* — anything else: the gripper opens (a gripper closed on nothing reopens) and the
//!    field proper leads the end effector to the grasp pose.
//!
//! **The approach field.** d is the distance to the nearest point τ(s*) in the metric
//! (position, `yaw_scale`·yaw), found by a global search over τ's segments (the approach never
//! doubles back, so the nearest point is unique up to ties, which go to the earlier segment).
//! We use the gradient of ½d² rather than of d: ∇(½d²) = x − τ(s*) (envelope theorem), so the
//! attraction −α(x − τ(s*)) is a linear spring that vanishes smoothly at d = 0 — the unit
//! gradient ∇d is discontinuous there and makes a rollout chatter across the curve. Far away the
//! spring is saturated at `max_attraction` per step, and the total command is capped at the
//! speed limit.
//!
//! **The approach cone (re-approach from above).** The nearest point of a gripper that stands
//! beside the cube at grasp height is the bottom of the descent: a plain spring would sweep the
//! open jaws sideways into the cube. So the target may descend only as the gripper closes in on
//! it: its height is raised to at least τ(s*).z + `cone_slope`·(e − `tube`)⁺, where e is the
//! lateral distance to τ(s*) plus `yaw_scale`·|yaw error| plus how far the gripper is from fully
//! open, capped at the pre-grasp height (where the open fingers clear the cube). A displaced
//! gripper therefore rises, comes over the cube, turns, opens, and descends inside the tube; a
//! gripper on τ (e = 0) is never affected. While the target is raised, the reference velocity
//! fades out over 1 cm of raise so the field stays continuous.
//!
//! **Cube clearance.** In the approach, the part of the command that would drive a gripper
//! sphere (the planner's collision model) closer to the cube than `clearance` is removed (a
//! velocity filter in the spirit of a control barrier function).

use crate::demos::{GraspLaw, gripper_spheres};
use crate::math::{cube_yaw_of, norm3, wrap_pi};
use crate::planner::{Obstacle, Sphere, Yaw, box_sdf_at, sphere_world};
use crate::scripted::grasp_height;
use vfaug_protocol::episodes::Episode;
use vfaug_protocol::{Action, Config, FieldConfig, Observation};

/// A pose: position and yaw.
type Pose4 = [f32; 4];

/// The demonstration's approach as the field sees it, in the cube frame of its start.
#[derive(Debug, Clone)]
pub struct Reference {
    /// States x_j in the cube frame, j = 0 ..= the grasp pose.
    x: Vec<Pose4>,
    /// Velocities ḟ_j in the cube frame (zero at the grasp pose).
    f: Vec<Pose4>,
    /// First step whose gripper command closes (the grasp pose), in the demonstration.
    j_close: usize,
    /// The step at which the demonstration's lift starts.
    j_lift: usize,
}

impl Reference {
    /// Builds the reference from an executed demonstration.
    pub fn from_episode(ep: &Episode) -> Self {
        let n = ep.obs.len();
        let c0 = ep.obs.first().map_or([0.0; 3], |o| [o[6], o[7], o[8]]);
        let yaw0 = ep.init[7];
        let to_cube = |o: &[f32; vfaug_protocol::OBS_DIM]| -> Pose4 {
            let yaw = libm::atan2f(o[4], o[3]);
            let (s, c) = (libm::sinf(-yaw0), libm::cosf(-yaw0));
            let (dx, dy) = (o[0] - c0[0], o[1] - c0[1]);
            [c * dx - s * dy, s * dx + c * dy, o[2], wrap_pi(yaw - yaw0)]
        };
        let j_close = ep
            .actions
            .iter()
            .position(|a| a[4] > -1.0 + 1e-6)
            .unwrap_or(n.saturating_sub(1));
        let j_lift = (j_close..ep.actions.len())
            .find(|&j| ep.actions[j][2] > 1e-6)
            .unwrap_or(j_close);
        let x: Vec<Pose4> = ep.obs.iter().take(j_close + 1).map(to_cube).collect();
        let mut f = vec![[0.0; 4]; x.len()];
        for j in 0..x.len().saturating_sub(1) {
            for d in 0..3 {
                f[j][d] = x[j + 1][d] - x[j][d];
            }
            f[j][3] = wrap_pi(x[j + 1][3] - x[j][3]);
        }
        Self {
            x,
            f,
            j_close,
            j_lift,
        }
    }

    /// Number of reference states (the approach, grasp pose included).
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True when the reference has no states.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// The demonstration step at which the gripper starts closing (the grasp pose).
    pub fn j_close(&self) -> usize {
        self.j_close
    }

    /// The demonstration step at which the lift starts.
    pub fn j_lift(&self) -> usize {
        self.j_lift
    }

    /// The reference state at step j in the cube frame (position + yaw).
    pub fn state(&self, j: usize) -> Pose4 {
        self.x[j.min(self.x.len().saturating_sub(1))]
    }
}

/// Where the reference is anchored: the cube's position and the rotation applied to τ.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Anchor {
    xy: [f32; 2],
    sin: f32,
    cos: f32,
    yaw: f32,
}

impl Anchor {
    fn new(xy: [f32; 2], yaw: f32) -> Self {
        Self {
            xy,
            sin: libm::sinf(yaw),
            cos: libm::cosf(yaw),
            yaw,
        }
    }
    fn pose(&self, p: Pose4) -> Pose4 {
        let (s, c) = (self.sin, self.cos);
        [
            self.xy[0] + c * p[0] - s * p[1],
            self.xy[1] + s * p[0] + c * p[1],
            p[2],
            wrap_pi(p[3] + self.yaw),
        ]
    }
    fn vel(&self, v: Pose4) -> Pose4 {
        let (s, c) = (self.sin, self.cos);
        [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2], v[3]]
    }
}

/// Which law produced a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// The approach field toward the grasp pose (gripper opening).
    Approach,
    /// Closing at the grasp pose.
    Close,
    /// Lifting the held cube.
    Lift,
}

/// What the field commands at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldCommand {
    /// The action a = ẋ·dt (per control step).
    pub action: Action,
    /// The phase: the projection s* on τ in the approach, τ's end when closing, one more when
    /// lifting.
    pub phase: f32,
    /// Distance to the reference in the (position, scaled yaw) metric (m).
    pub distance: f32,
    /// The approach target was raised by the cone (the gripper is re-approaching from above).
    pub raised: bool,
    /// The law in force.
    pub mode: Mode,
}

/// The velocity field around one demonstration.
#[derive(Debug, Clone)]
pub struct VelocityField {
    r: Reference,
    p: FieldConfig,
    law: GraspLaw,
    yaw_limit: f32,
    yaw0: f32,
    spheres: Vec<Sphere>,
    cube_half: f64,
    max_opening: f32,
    pregrasp_z: f32,
    grasp_z: f32,
    /// The grasp yaw in the demonstration's cube frame (a multiple of a quarter turn).
    grasp_yaw: f32,
    /// End-effector height at which the open fingertips clear the cube's top by 1.5 cm.
    clear_z: f32,
    /// Horizontal distance from the cube within which the open gripper can touch it.
    reach: f32,
}

/// Decomposes an observation: end-effector pose, cube xy and yaw.
fn read_obs(o: &Observation) -> (Pose4, [f32; 2], f32) {
    let yaw = libm::atan2f(o.ee_yaw_cos_sin[1], o.ee_yaw_cos_sin[0]);
    let cube_yaw = cube_yaw_of(o.cube_quat);
    (
        [o.ee_pos[0], o.ee_pos[1], o.ee_pos[2], yaw],
        [o.cube_pos[0], o.cube_pos[1]],
        cube_yaw,
    )
}

impl VelocityField {
    /// The field around `demo`.
    pub fn new(demo: &Episode, cfg: &Config) -> Self {
        let task = &cfg.task;
        let field = &cfg.field;
        let r = Reference::from_episode(demo);
        let q = core::f32::consts::FRAC_PI_2;
        let grasp_yaw = libm::roundf(r.x.last().map_or(0.0, |g| g[3]) / q) * q;
        Self {
            grasp_yaw,
            r,
            p: field.clone(),
            law: GraspLaw::new(cfg),
            yaw_limit: task.workspace.yaw_limit_deg.to_radians(),
            yaw0: demo.init[7],
            spheres: gripper_spheres(task),
            cube_half: 0.5 * task.cube.size as f64,
            max_opening: task.gripper.max_opening,
            pregrasp_z: grasp_height(task) + cfg.planner.pregrasp_above,
            grasp_z: grasp_height(task),
            clear_z: (task.cube.size + task.gripper.tip_below_ee + 0.015)
                .max(grasp_height(task) + 0.01),
            reach: 0.5 * task.gripper.palm_size[0].max(task.gripper.max_opening)
                + task.gripper.finger_size[0]
                + std::f32::consts::FRAC_1_SQRT_2 * task.cube.size
                + 0.015,
        }
    }

    /// The reference.
    pub fn reference(&self) -> &Reference {
        &self.r
    }

    /// The anchor for the cube at `cube_xy`, `cube_yaw` and a gripper at yaw `ee_yaw`: of the
    /// rotations that map the demonstration's cube onto this one (every quarter turn), the one
    /// whose grasp yaw is closest to `ee_yaw` and inside the yaw limits.
    fn anchor(&self, cube_xy: [f32; 2], cube_yaw: f32, ee_yaw: f32) -> Anchor {
        let grasp_rel = self.grasp_yaw;
        let q = core::f32::consts::FRAC_PI_2;
        let base = cube_yaw - self.yaw0;
        let mut best = (f32::INFINITY, self.yaw0 + base);
        for m in -2..=2 {
            let yaw = self.yaw0 + base + m as f32 * q;
            let grasp = wrap_pi(grasp_rel + yaw);
            let err = wrap_pi(grasp - ee_yaw).abs();
            // Outside the limits counts as far (but is still better than nothing).
            let cost = err
                + if grasp.abs() > self.yaw_limit {
                    10.0
                } else {
                    0.0
                };
            if cost < best.0 {
                best = (cost, yaw);
            }
        }
        Anchor::new(cube_xy, wrap_pi(best.1))
    }

    /// Removes from `v` every component that drives a gripper sphere within `clearance` of the
    /// cube further toward it.
    fn keep_clear(&self, x: Pose4, cube: [f32; 3], cube_yaw: f32, v: &mut [f32; 3]) {
        let cube = Obstacle {
            name: String::new(),
            center: cube.map(f64::from),
            half: [self.cube_half; 3],
            yaw: cube_yaw as f64,
            active: (0, 1),
        };
        let xw = x.map(f64::from);
        let (g_yaw, c_yaw) = (Yaw::of(xw[3]), Yaw::of(cube.yaw));
        for sp in &self.spheres {
            let (c, _) = sphere_world(&xw, g_yaw, sp);
            let (sd, n) = box_sdf_at(&cube, c_yaw, c);
            if sd - sp.radius >= self.p.clearance as f64 {
                continue;
            }
            let n = n.map(|c| c as f32);
            let vn = v[0] * n[0] + v[1] * n[1] + v[2] * n[2];
            if vn < 0.0 {
                for k in 0..3 {
                    v[k] -= vn * n[k];
                }
            }
        }
    }

    /// The metric vector of a world pose.
    fn z(&self, x: Pose4) -> [f32; 4] {
        [x[0], x[1], x[2], self.p.yaw_scale * x[3]]
    }

    /// The nearest point of the anchored τ to `x`: its phase, pose and velocity (world frame).
    fn project(&self, a: &Anchor, x: Pose4) -> (f32, Pose4, Pose4) {
        let n = self.r.len();
        if n == 0 {
            return (0.0, x, [0.0; 4]);
        }
        if n == 1 {
            return (0.0, a.pose(self.r.x[0]), [0.0; 4]);
        }
        let zs = self.z(x);
        let ys = self.p.yaw_scale;
        let mut best = (f32::INFINITY, 0usize, 0.0f32);
        let mut pa = self.z(a.pose(self.r.x[0]));
        for j in 0..n - 1 {
            let pb = self.z(a.pose(self.r.x[j + 1]));
            let mut d = [0.0f32; 4];
            let mut w = [0.0f32; 4];
            for k in 0..4 {
                d[k] = pb[k] - pa[k];
                w[k] = zs[k] - pa[k];
            }
            // Yaw differences are angles (scaled): wrap them.
            d[3] = ys * wrap_pi(d[3] / ys);
            w[3] = ys * wrap_pi(w[3] / ys);
            let dd: f32 = d.iter().map(|v| v * v).sum();
            let u = if dd > 1e-12 {
                (w.iter().zip(&d).map(|(a, b)| a * b).sum::<f32>() / dd).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let dist2: f32 = (0..4).map(|k| (w[k] - u * d[k]).powi(2)).sum();
            if dist2 < best.0 {
                best = (dist2, j, u);
            }
            pa = pb;
        }
        let (_, j, u) = best;
        let lerp = |p: Pose4, q: Pose4| -> Pose4 {
            [
                p[0] + u * (q[0] - p[0]),
                p[1] + u * (q[1] - p[1]),
                p[2] + u * (q[2] - p[2]),
                p[3] + u * wrap_pi(q[3] - p[3]),
            ]
        };
        let x_ref = lerp(self.r.x[j], self.r.x[j + 1]);
        let f_ref = lerp(self.r.f[j], self.r.f[j + 1]);
        (j as f32 + u, a.pose(x_ref), a.vel(f_ref))
    }

    /// The field's command at an observed state.
    pub fn act(&self, obs: &Observation) -> FieldCommand {
        let end = self.r.len().saturating_sub(1) as f32;
        if self.law.held(obs) {
            return FieldCommand {
                action: self.law.lift(obs),
                phase: end + 1.0,
                distance: 0.0,
                raised: false,
                mode: Mode::Lift,
            };
        }
        let (x, cube_xy, cube_yaw) = read_obs(obs);
        let anchor = self.anchor(cube_xy, cube_yaw, x[3]);
        // The grasp keyframe in the cube frame: over the cube's centre at grasp height, turned
        // by the quarter turn the demonstration grasped with.
        let grasp = anchor.pose([0.0, 0.0, self.grasp_z, self.grasp_yaw]);
        let closing = obs.gripper_target < self.max_opening - 0.001;
        if self.law.captured(x, grasp, closing) {
            let eg = [x[0] - grasp[0], x[1] - grasp[1], x[2] - grasp[2]];
            let eg_yaw = wrap_pi(x[3] - grasp[3]).abs();
            let distance = (norm3(eg).powi(2) + (self.p.yaw_scale * eg_yaw).powi(2)).sqrt();
            return FieldCommand {
                action: self.law.close(x, grasp),
                phase: end,
                distance,
                raised: false,
                mode: Mode::Close,
            };
        }

        let (s, mut target, f) = self.project(&anchor, x);
        let e = [x[0] - target[0], x[1] - target[1], x[2] - target[2]];
        let e_yaw = wrap_pi(x[3] - target[3]);
        let distance = (norm3(e).powi(2) + (self.p.yaw_scale * e_yaw).powi(2)).sqrt();
        // The cone: how far the gripper is from descending safely at the target.
        let lateral = (e[0] * e[0] + e[1] * e[1]).sqrt()
            + self.p.yaw_scale * e_yaw.abs()
            + (self.max_opening - obs.gripper_opening - 0.002).max(0.0);
        let floor = (target[2] + self.p.cone_slope * (lateral - self.p.tube).max(0.0))
            .min(self.pregrasp_z.max(target[2]));
        let raise = (floor - target[2]).max(0.0);
        target[2] += raise;
        let w = (1.0 - raise / 0.01).clamp(0.0, 1.0);
        let (mut v, mut vyaw) = self.law.spring(x, target, f.map(|c| c * w));
        if raise > 0.0 {
            // Re-approaching near the cube with the fingertips below its top: rise first. A
            // sideways move or a turn would sweep the open jaws (12 cm across) into the cube;
            // full lateral speed and turning return as the tips clear the top.
            let r = obs.cube_rel_ee;
            if (r[0] * r[0] + r[1] * r[1]).sqrt() < self.reach {
                let lam = ((x[2] - self.grasp_z) / (self.clear_z - self.grasp_z)).clamp(0.0, 1.0);
                v[0] *= lam;
                v[1] *= lam;
                vyaw *= lam;
                v[2] = v[2].max(self.p.max_attraction * (1.0 - lam));
            }
        }
        self.keep_clear(x, obs.cube_pos, cube_yaw, &mut v);
        FieldCommand {
            action: Action {
                delta_pos: v,
                delta_yaw: vyaw,
                grip: -1.0,
            },
            phase: s,
            distance,
            raised: raise > 0.0,
            mode: Mode::Approach,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vfaug_protocol::episodes::{EpisodeId, Source};

    /// An episode from (position, yaw, grip) per step, cube at the origin with yaw 0 (so the
    /// cube frame is the world frame), gripper open.
    fn episode(states: &[([f32; 3], f32, f32)]) -> Episode {
        let obs = states
            .iter()
            .map(|(p, yaw, _)| obs_at(*p, *yaw).to_array())
            .collect();
        let actions = states.iter().map(|s| [0.0, 0.0, 0.0, 0.0, s.2]).collect();
        Episode {
            id: EpisodeId {
                source: Source::Demo,
                demo_id: 0,
                k: 0,
            },
            success: true,
            init: [0.0; 8],
            obs,
            actions,
        }
    }

    fn obs_at(p: [f32; 3], yaw: f32) -> Observation {
        let cube = [0.0, 0.0, 0.025];
        Observation {
            ee_pos: p,
            ee_yaw_cos_sin: [yaw.cos(), yaw.sin()],
            gripper_opening: 0.09,
            cube_pos: cube,
            cube_quat: [0.0, 0.0, 0.0, 1.0],
            cube_rel_ee: [cube[0] - p[0], cube[1] - p[1], cube[2] - p[2]],
            gripper_target: 0.09,
        }
    }

    fn field(ep: &Episode) -> VelocityField {
        VelocityField::new(ep, &Config::default())
    }

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() < 1e-6
    }

    /// A high straight reference along +x, then a last (grasp) state.
    fn high_line() -> Vec<([f32; 3], f32, f32)> {
        let mut s: Vec<_> = (0..20)
            .map(|j| ([-0.2 + 0.01 * j as f32, 0.0, 0.3], 0.0, -1.0))
            .collect();
        s.push(([-0.2 + 0.01 * 19.0, 0.0, 0.3], 0.0, 1.0));
        s
    }

    #[test]
    fn straight_reference_nearest_point_and_field_value() {
        let f = field(&episode(&high_line()));
        let c = f.act(&obs_at([-0.145, 0.02, 0.3], 0.0));
        // Nearest point (−0.145, 0, 0.3): phase 5.5, offset 2 cm in y.
        assert!(close(c.phase, 5.5), "{}", c.phase);
        assert!(close(c.distance, 0.02));
        assert_eq!(c.mode, Mode::Approach);
        // Far above the cube, the cone keeps the target where it is (it is capped at the
        // pre-grasp height, below the reference), so: ḟ = (0.01, 0, 0); attraction −α·dt·e.
        let a = c.action.delta_pos;
        assert!(
            close(a[0], 0.01) && close(a[1], -0.006) && close(a[2], 0.0),
            "{a:?}"
        );
        assert_eq!(c.action.grip, -1.0);
        // On the curve the field is the reference velocity alone: no chattering term.
        let on = f.act(&obs_at([-0.17, 0.0, 0.3], 0.0));
        assert!(close(on.phase, 3.0) && on.distance < 1e-6, "{on:?}");
        assert!(close(on.action.delta_pos[0], 0.01) && close(on.action.delta_pos[1], 0.0));
    }

    #[test]
    fn the_same_observation_gets_the_same_label() {
        let f = field(&episode(&high_line()));
        let o = obs_at([-0.1, 0.03, 0.28], 0.1);
        assert_eq!(f.act(&o), f.act(&o));
    }

    /// A descent onto the cube at the origin: a gripper beside the cube at grasp height must not
    /// be pulled sideways at that height (into the cube), but up.
    #[test]
    fn beside_the_cube_at_grasp_height_the_field_rises() {
        let mut s: Vec<_> = (0..=8)
            .map(|j| ([0.0, 0.0, 0.105 - 0.01 * j as f32], 0.0, -1.0))
            .collect();
        s.push(([0.0, 0.0, 0.025], 0.0, 1.0));
        let f = field(&episode(&s));
        let c = f.act(&obs_at([0.0, 0.06, 0.025], 0.0));
        assert_eq!(c.mode, Mode::Approach);
        assert!(c.raised, "{c:?}");
        let a = c.action.delta_pos;
        assert!(a[2] > 0.005, "rises: {a:?}");
        assert!(a[2] > a[1].abs(), "more up than sideways: {a:?}");
        // Inside the tube above the cube it descends.
        let d = f.act(&obs_at([0.0, 0.0, 0.06], 0.0));
        assert!(!d.raised && d.action.delta_pos[2] < 0.0, "{d:?}");
    }

    #[test]
    fn closes_only_at_the_grasp_pose() {
        let mut s: Vec<_> = (0..=4)
            .map(|j| ([0.0, 0.0, 0.065 - 0.01 * j as f32], 0.0, -1.0))
            .collect();
        s.push(([0.0, 0.0, 0.025], 0.0, 1.0));
        let f = field(&episode(&s));
        let far = f.act(&obs_at([0.02, 0.0, 0.025], 0.0));
        assert!(
            far.mode == Mode::Approach && far.action.grip == -1.0,
            "{far:?}"
        );
        let near = f.act(&obs_at([0.0, 0.0, 0.025], 0.0));
        assert!(
            near.mode == Mode::Close && near.action.grip > 0.0,
            "{near:?}"
        );
        // A gripper half closed away from the cube reopens.
        let mut o = obs_at([0.0, 0.08, 0.05], 0.0);
        o.gripper_opening = 0.05;
        o.gripper_target = 0.03;
        let c = f.act(&o);
        assert!(c.mode == Mode::Approach && c.action.grip == -1.0, "{c:?}");
    }

    #[test]
    fn reference_is_reanchored_to_a_moved_cube() {
        let ep = episode(&high_line());
        let f = field(&ep);
        // The cube moved by (0, 0.05): the reference moves with it.
        let mut o = obs_at([-0.17, 0.05, 0.3], 0.0);
        o.cube_pos = [0.0, 0.05, 0.025];
        let c = f.act(&o);
        assert!(c.distance < 1e-6 && close(c.phase, 3.0), "{c:?}");
        // Turned by 90°: a quarter turn is the same cube, nothing changes.
        let mut o = obs_at([-0.17, 0.0, 0.3], 0.0);
        let h = std::f32::consts::FRAC_PI_4;
        o.cube_quat = [0.0, 0.0, h.sin(), h.cos()];
        let c = f.act(&o);
        assert!(c.distance < 1e-5, "{c:?}");
    }
}
