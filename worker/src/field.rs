//! The corrective velocity field ẋ = −α∇d(x) + ḟ(s) around one demonstration (Eq. 2).
//!
//! The reference τ is the *executed* demonstration: time-indexed states x_j (end-effector position
//! and yaw), their velocities ḟ_j = x_{j+1} − x_j, gripper openings and gripper commands g_j.
//!
//! **Phase.** The state is projected continuously onto the polyline of τ in the metric
//! z = (position, `yaw_scale`·yaw, `grip_scale`·opening). Including the opening matters: while the
//! gripper closes the end effector stands still, and a position-only projection would skip the
//! hold-and-close part. The search covers only segments in a window `[s, s + window]` ahead of
//! the current phase s, so s never moves backwards and a path that doubles back (descend, then
//! lift along the same line) cannot make the state jump phase. Where the reference stands still
//! entirely (the hold after closing) the distance is flat along the phase; a tiny preference for
//! nominal progress (`progress_scale` m per step away from s + 1) breaks that tie, so holds last
//! as long as in the demonstration.
//!
//! **Smooth attraction.** d is the distance to the nearest point τ(s*). We use the gradient of
//! ½d² rather than of d: ∇(½d²) = x − τ(s*) (envelope theorem), so the attraction
//! −α(x − τ(s*)) is a linear spring that vanishes smoothly at d = 0 — the unit gradient ∇d is
//! discontinuous there and makes a rollout chatter across the curve. Far away the spring is
//! saturated at `max_attraction` per step, and the total command is capped at the speed limit.
//! α is in 1/s; per control step the spring closes α·dt of the offset (≤ 1 by validation).
//!
//! **Gripper gating.** The command follows g at the current phase, except that a closing command
//! is replaced by "open" unless the state is within `capture_tol` (and `capture_yaw_deg`) of the
//! reference: the gripper never closes in mid-air away from the cube, and the phase (which
//! includes the opening) waits at the start of the closing until the grasp pose is reached.
//!
//! **Cube clearance.** Before the grasp closes, the part of the command that would drive a
//! gripper sphere (the planner's collision model) closer to the cube than `clearance` is
//! removed (a velocity filter in the spirit of a control barrier function). Without it a start
//! displaced low beside the cube is pulled straight at the reference and knocks the cube over.
//!
//! **Object-relative.** Until the gripper starts closing, τ is expressed in the cube's frame at
//! the demonstration's start and re-anchored to the cube's current pose (yaw taken modulo a
//! quarter turn, the cube's symmetry), so a cube nudged during recovery still gets a consistent
//! field. From the closing on, the anchor is frozen: the cube then moves with the gripper.
//! If the cube is then found more than half an edge away from the frozen anchor (re-placed, or
//! dropped beside the jaws), the grasp is lost: the field starts over with a global phase search
//! before the closing, re-anchored to the cube where it now is, so the gripper reopens and goes
//! after it.

use crate::demos::gripper_spheres;
use crate::math::{closest_quarter_turn, wrap_pi};
use crate::planner::{Obstacle, Sphere, box_sdf, sphere_world};
use vfaug_protocol::episodes::Episode;
use vfaug_protocol::{Action, FieldConfig, Observation, TaskConfig};

/// A pose: position and yaw.
type Pose4 = [f32; 4];

/// The demonstration as the field sees it, in the cube frame of the demonstration's start.
#[derive(Debug, Clone)]
pub struct Reference {
    /// States x_j in the cube frame.
    x: Vec<Pose4>,
    /// Velocities ḟ_j in the cube frame (zero after the last step).
    f: Vec<Pose4>,
    /// Gripper opening at j.
    opening: Vec<f32>,
    /// Gripper command at j.
    grip: Vec<f32>,
    /// First step whose gripper command starts closing.
    j_close: usize,
}

impl Reference {
    /// Builds the reference from an executed demonstration.
    pub fn from_episode(ep: &Episode) -> Self {
        let n = ep.obs.len();
        let c0 = ep.obs.first().map_or([0.0; 3], |o| [o[6], o[7], o[8]]);
        let yaw0 = ep.init[7];
        let to_cube = |o: &[f32; 16]| -> Pose4 {
            let yaw = libm::atan2f(o[4], o[3]);
            let (s, c) = (libm::sinf(-yaw0), libm::cosf(-yaw0));
            let (dx, dy) = (o[0] - c0[0], o[1] - c0[1]);
            [c * dx - s * dy, s * dx + c * dy, o[2], wrap_pi(yaw - yaw0)]
        };
        let x: Vec<Pose4> = ep.obs.iter().map(to_cube).collect();
        let mut f = vec![[0.0; 4]; n];
        for j in 0..n.saturating_sub(1) {
            for d in 0..3 {
                f[j][d] = x[j + 1][d] - x[j][d];
            }
            f[j][3] = wrap_pi(x[j + 1][3] - x[j][3]);
        }
        let opening = ep.obs.iter().map(|o| o[5]).collect();
        let grip: Vec<f32> = ep.actions.iter().map(|a| a[4]).collect();
        let j_close = grip.iter().position(|&g| g > -1.0 + 1e-6).unwrap_or(n);
        Self {
            x,
            f,
            opening,
            grip,
            j_close,
        }
    }

    /// Number of reference states.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True when the reference has no states.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// First step at which the gripper starts closing.
    pub fn j_close(&self) -> usize {
        self.j_close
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
    yaw: f32,
}

impl Anchor {
    fn pose(&self, p: Pose4) -> Pose4 {
        let (s, c) = (libm::sinf(self.yaw), libm::cosf(self.yaw));
        [
            self.xy[0] + c * p[0] - s * p[1],
            self.xy[1] + s * p[0] + c * p[1],
            p[2],
            wrap_pi(p[3] + self.yaw),
        ]
    }
    fn vel(&self, v: Pose4) -> Pose4 {
        let (s, c) = (libm::sinf(self.yaw), libm::cosf(self.yaw));
        [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2], v[3]]
    }
}

/// What the field commands at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldCommand {
    /// The action a = ẋ·dt (per control step).
    pub action: Action,
    /// The projected phase s.
    pub phase: f32,
    /// Distance to the reference in the (position, scaled yaw) metric (m).
    pub distance: f32,
    /// The reference asked to close but the gripper was held open (outside the capture tolerance).
    pub gated: bool,
}

/// The velocity field around one demonstration, with its phase state.
#[derive(Debug, Clone)]
pub struct VelocityField {
    r: Reference,
    p: FieldConfig,
    dt: f32,
    max_step: f32,
    max_yaw_step: f32,
    yaw0: f32,
    phase: f32,
    /// True until the first query after `set_phase`: the phase may stay where it was set.
    fresh: bool,
    anchor: Anchor,
    spheres: Vec<Sphere>,
    cube_half: f64,
}

/// Decomposes an observation: end-effector pose, opening, cube xy and yaw.
fn read_obs(o: &Observation) -> (Pose4, f32, [f32; 2], f32) {
    let yaw = libm::atan2f(o.ee_yaw_cos_sin[1], o.ee_yaw_cos_sin[0]);
    let q = o.cube_quat;
    // Yaw of the cube's x axis projected on the table.
    let xx = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]);
    let xy = 2.0 * (q[0] * q[1] + q[3] * q[2]);
    let cube_yaw = libm::atan2f(xy, xx);
    (
        [o.ee_pos[0], o.ee_pos[1], o.ee_pos[2], yaw],
        o.gripper_opening,
        [o.cube_pos[0], o.cube_pos[1]],
        cube_yaw,
    )
}

impl VelocityField {
    /// The field around `demo`, with phase 0.
    pub fn new(demo: &Episode, field: &FieldConfig, task: &TaskConfig) -> Self {
        let r = Reference::from_episode(demo);
        let yaw0 = demo.init[7];
        let c0 = demo.obs.first().map_or([0.0; 2], |o| [o[6], o[7]]);
        Self {
            r,
            p: field.clone(),
            dt: task.control_dt(),
            max_step: task.workspace.max_step * field.speed_fraction,
            max_yaw_step: task.workspace.max_yaw_step_deg.to_radians(),
            yaw0,
            phase: 0.0,
            fresh: true,
            anchor: Anchor { xy: c0, yaw: yaw0 },
            spheres: gripper_spheres(task),
            cube_half: 0.5 * task.cube.size as f64,
        }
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
        for sp in &self.spheres {
            let (c, _) = sphere_world(&xw, sp);
            let (sd, n) = box_sdf(&cube, c);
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

    /// The reference.
    pub fn reference(&self) -> &Reference {
        &self.r
    }

    /// The current phase.
    pub fn phase(&self) -> f32 {
        self.phase
    }

    /// Sets the phase (e.g. the demonstration step a perturbed start was taken from).
    pub fn set_phase(&mut self, s: f32) {
        self.phase = s.clamp(0.0, (self.r.len().saturating_sub(1)) as f32);
        self.fresh = true;
    }

    /// The phase has reached the end of the reference.
    pub fn at_end(&self) -> bool {
        self.phase >= (self.r.len().saturating_sub(1)) as f32 - 1e-3
    }

    fn update_anchor(&mut self, cube_xy: [f32; 2], cube_yaw: f32) {
        if (self.phase as usize) < self.r.j_close {
            let d = closest_quarter_turn(cube_yaw - self.yaw0, 0.0);
            self.anchor = Anchor {
                xy: cube_xy,
                yaw: self.yaw0 + d,
            };
        }
    }

    /// The metric vector of a world pose and opening.
    fn z(&self, x: Pose4, opening: f32) -> [f32; 5] {
        [
            x[0],
            x[1],
            x[2],
            self.p.yaw_scale * x[3],
            self.p.grip_scale * opening,
        ]
    }

    /// Projects onto segments `j_lo..j_hi` of the (world-anchored) reference; returns the best
    /// phase and its squared metric distance (plus the progress term when `progress` is given).
    fn project(
        &self,
        x: Pose4,
        opening: f32,
        j_lo: usize,
        j_hi: usize,
        progress: Option<f32>,
    ) -> f32 {
        let n = self.r.len();
        if n < 2 {
            return 0.0;
        }
        let zs = self.z(x, opening);
        let mut best = (f32::INFINITY, j_lo as f32);
        for j in j_lo..j_hi.min(n - 1) {
            let a = self.z(self.anchor.pose(self.r.x[j]), self.r.opening[j]);
            let b = self.z(self.anchor.pose(self.r.x[j + 1]), self.r.opening[j + 1]);
            let mut d = [0.0f32; 5];
            let mut w = [0.0f32; 5];
            for k in 0..5 {
                d[k] = b[k] - a[k];
                w[k] = zs[k] - a[k];
            }
            // Yaw differences are angles (scaled): wrap them.
            let ys = self.p.yaw_scale;
            d[3] = ys * wrap_pi(d[3] / ys);
            w[3] = ys * wrap_pi(w[3] / ys);
            let dd: f32 = d.iter().map(|v| v * v).sum();
            let u = if dd > 1e-12 {
                (w.iter().zip(&d).map(|(a, b)| a * b).sum::<f32>() / dd).clamp(0.0, 1.0)
            } else {
                // A standing segment: any point is as near; take the nominal progress.
                progress.map_or(0.0, |s| (s - j as f32).clamp(0.0, 1.0))
            };
            let mut dist2: f32 = (0..5).map(|k| (w[k] - u * d[k]).powi(2)).sum();
            let s = j as f32 + u;
            if let Some(sp) = progress {
                dist2 += (self.p.progress_scale * (s - sp)).powi(2);
            }
            if dist2 < best.0 {
                best = (dist2, s);
            }
        }
        best.1
    }

    /// Finds the phase of a state by a global search over the reference before the grasp closes
    /// (for starts far from any known phase, e.g. uniform in the workspace).
    pub fn global_phase(&mut self, obs: &Observation) -> f32 {
        let (x, opening, cube_xy, cube_yaw) = read_obs(obs);
        self.phase = 0.0;
        self.update_anchor(cube_xy, cube_yaw);
        let hi = self.r.j_close.max(1);
        let s = self.project(x, opening, 0, hi, None);
        self.set_phase(s);
        s
    }

    /// Interpolated reference pose, velocity and grip at phase s (world frame).
    fn at(&self, s: f32) -> (Pose4, Pose4, f32) {
        let n = self.r.len();
        let j = (s.floor() as usize).min(n.saturating_sub(1));
        let u = s - j as f32;
        let j1 = (j + 1).min(n - 1);
        let lerp = |a: Pose4, b: Pose4| -> Pose4 {
            [
                a[0] + u * (b[0] - a[0]),
                a[1] + u * (b[1] - a[1]),
                a[2] + u * (b[2] - a[2]),
                a[3] + u * wrap_pi(b[3] - a[3]),
            ]
        };
        let x = lerp(self.r.x[j], self.r.x[j1]);
        let f = lerp(self.r.f[j], self.r.f[j1]);
        let gi = j.min(self.r.grip.len().saturating_sub(1));
        let g = self.r.grip.get(gi).copied().unwrap_or(-1.0);
        (self.anchor.pose(x), self.anchor.vel(f), g)
    }

    /// The field's command at an observed state; advances the phase.
    pub fn act(&mut self, obs: &Observation) -> FieldCommand {
        let (x, opening, cube_xy, cube_yaw) = read_obs(obs);
        if (self.phase as usize) >= self.r.j_close {
            let (dx, dy) = (
                cube_xy[0] - self.anchor.xy[0],
                cube_xy[1] - self.anchor.xy[1],
            );
            if (dx * dx + dy * dy).sqrt() > self.cube_half as f32 {
                self.global_phase(obs);
            }
        }
        self.update_anchor(cube_xy, cube_yaw);
        let s0 = self.phase;
        let progress = if self.fresh { s0 } else { s0 + 1.0 };
        self.fresh = false;
        let lo = s0.floor() as usize;
        let s = self
            .project(
                x,
                opening,
                lo,
                lo + self.p.window as usize + 1,
                Some(progress),
            )
            .max(s0);
        self.phase = s;
        let (xr, f, g) = self.at(s);

        // e = x − τ(s): the gradient of ½d².
        let e = [
            x[0] - xr[0],
            x[1] - xr[1],
            x[2] - xr[2],
            wrap_pi(x[3] - xr[3]),
        ];
        let k = self.p.alpha * self.dt;
        let mut att = [-k * e[0], -k * e[1], -k * e[2]];
        let n_att = (att[0] * att[0] + att[1] * att[1] + att[2] * att[2]).sqrt();
        if n_att > self.p.max_attraction {
            att.iter_mut()
                .for_each(|v| *v *= self.p.max_attraction / n_att);
        }
        let mut v = [f[0] + att[0], f[1] + att[1], f[2] + att[2]];
        let nv = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if nv > self.max_step {
            v.iter_mut().for_each(|c| *c *= self.max_step / nv);
        }
        let vyaw = (f[3] - k * e[3]).clamp(-self.max_yaw_step, self.max_yaw_step);
        if (s as usize) < self.r.j_close {
            self.keep_clear(x, obs.cube_pos, cube_yaw, &mut v);
        }

        let pos_err = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
        let distance = (pos_err * pos_err + (self.p.yaw_scale * e[3]).powi(2)).sqrt();
        let closing = g > -1.0 + 1e-6 && (s as usize) <= self.r.j_close + 1;
        let outside =
            pos_err > self.p.capture_tol || e[3].abs() > self.p.capture_yaw_deg.to_radians();
        let gated = closing && outside;
        let grip = if gated { -1.0 } else { g };
        FieldCommand {
            action: Action {
                delta_pos: v,
                delta_yaw: vyaw,
                grip,
            },
            phase: s,
            distance,
            gated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vfaug_protocol::episodes::{EpisodeId, Source};

    /// An episode from (position, yaw, opening, grip) per step, cube at the origin with yaw 0
    /// (so the cube frame is the world frame).
    fn episode(states: &[([f32; 3], f32, f32, f32)]) -> Episode {
        let obs = states
            .iter()
            .map(|(p, yaw, open, _)| {
                Observation {
                    ee_pos: *p,
                    ee_yaw_cos_sin: [yaw.cos(), yaw.sin()],
                    gripper_opening: *open,
                    cube_pos: [0.0, 0.0, 0.025],
                    cube_quat: [0.0, 0.0, 0.0, 1.0],
                    cube_rel_ee: [0.0; 3],
                }
                .to_array()
            })
            .collect();
        let actions = states.iter().map(|s| [0.0, 0.0, 0.0, 0.0, s.3]).collect();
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

    fn obs_at(p: [f32; 3], yaw: f32, opening: f32) -> Observation {
        Observation {
            ee_pos: p,
            ee_yaw_cos_sin: [yaw.cos(), yaw.sin()],
            gripper_opening: opening,
            cube_pos: [0.0, 0.0, 0.025],
            cube_quat: [0.0, 0.0, 0.0, 1.0],
            cube_rel_ee: [0.0; 3],
        }
    }

    fn field(ep: &Episode, window: u32) -> VelocityField {
        let cfg = FieldConfig {
            window,
            ..FieldConfig::default()
        };
        VelocityField::new(ep, &cfg, &TaskConfig::default())
    }

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() < 1e-6
    }

    #[test]
    fn straight_reference_nearest_point_and_field_value() {
        let states: Vec<_> = (0..20)
            .map(|j| ([0.01 * j as f32, 0.0, 0.1], 0.0, 0.09, -1.0))
            .collect();
        let mut f = field(&episode(&states), 30);
        let c = f.act(&obs_at([0.055, 0.02, 0.1], 0.0, 0.09));
        // Nearest point (0.055, 0, 0.1): phase 5.5, offset 2 cm in y.
        assert!(close(c.phase, 5.5), "{}", c.phase);
        assert!(close(c.distance, 0.02));
        // ḟ = (0.01, 0, 0); attraction −α·dt·e = −0.3 × (0, 0.02, 0).
        let a = c.action.delta_pos;
        assert!(
            close(a[0], 0.01) && close(a[1], -0.006) && close(a[2], 0.0),
            "{a:?}"
        );
        assert!(close(c.action.delta_yaw, 0.0));
        assert_eq!(c.action.grip, -1.0);
        // On the curve the field is the reference velocity alone: no chattering term.
        let mut g = field(&episode(&states), 30);
        let on = g.act(&obs_at([0.03, 0.0, 0.1], 0.0, 0.09));
        assert!(close(on.phase, 3.0) && close(on.distance, 0.0));
        assert!(close(on.action.delta_pos[0], 0.01) && close(on.action.delta_pos[1], 0.0));
    }

    #[test]
    fn piecewise_reference_nearest_point_and_field_value() {
        // +x for 5 steps, then +z.
        let mut states = Vec::new();
        for j in 0..=5 {
            states.push(([0.01 * j as f32, 0.0, 0.1], 0.0, 0.09, -1.0));
        }
        for j in 1..=8 {
            states.push(([0.05, 0.0, 0.1 + 0.01 * j as f32], 0.0, 0.09, -1.0));
        }
        let mut f = field(&episode(&states), 30);
        let c = f.act(&obs_at([0.06, 0.0, 0.13], 0.0, 0.09));
        // Nearest point (0.05, 0, 0.13) on the second leg: phase 5 + 3.
        assert!(close(c.phase, 8.0), "{}", c.phase);
        assert!(close(c.distance, 0.01));
        let a = c.action.delta_pos;
        assert!(
            close(a[0], -0.003) && close(a[1], 0.0) && close(a[2], 0.01),
            "{a:?}"
        );
        // Yaw error alone: attraction −α·dt·e_yaw, the reference turning at 0 rad/step.
        let mut g = field(&episode(&states), 30);
        let y = g.act(&obs_at([0.02, 0.0, 0.1], 0.05, 0.09));
        assert!(
            close(y.action.delta_yaw, -0.3 * 0.05),
            "{}",
            y.action.delta_yaw
        );
    }

    /// Descend to the cube, close, lift back along the same line: a state on the way down must
    /// keep its (descending) phase, not jump to the lift that passes through the same point.
    #[test]
    fn descend_then_lift_keeps_its_phase_near_the_overlap() {
        let mut states = Vec::new();
        for j in 0..=7 {
            states.push(([0.0, 0.0, 0.10 - 0.01 * j as f32], 0.0, 0.09, -1.0));
        }
        for j in 1..=5 {
            states.push(([0.0, 0.0, 0.03], 0.0, 0.09 - 0.008 * j as f32, 1.0));
        }
        for j in 1..=7 {
            states.push(([0.0, 0.0, 0.03 + 0.01 * j as f32], 0.0, 0.05, 1.0));
        }
        for window in [3u32, 40] {
            let mut f = field(&episode(&states), window);
            f.set_phase(2.0);
            let c = f.act(&obs_at([0.0, 0.0, 0.0605], 0.0, 0.09));
            assert!(
                (c.phase - 3.95).abs() < 1e-3,
                "window {window}: phase {}",
                c.phase
            );
            assert!(c.action.delta_pos[2] < 0.0, "still descending");
            assert_eq!(c.action.grip, -1.0);
        }
    }

    #[test]
    fn gripper_stays_open_outside_the_capture_tolerance() {
        let mut states = Vec::new();
        for j in 0..=4 {
            states.push(([0.0, 0.0, 0.07 - 0.01 * j as f32], 0.0, 0.09, -1.0));
        }
        // Step 5 is the first closing command; its observation still has the gripper open.
        for j in 0..=5 {
            states.push(([0.0, 0.0, 0.03], 0.0, 0.09 - 0.008 * j as f32, 1.0));
        }
        let ep = episode(&states);
        assert_eq!(Reference::from_episode(&ep).j_close(), 5);
        // At the closing phase but 2 cm off: the gripper is held open.
        let mut f = field(&ep, 10);
        f.set_phase(5.0);
        let far = f.act(&obs_at([0.02, 0.0, 0.03], 0.0, 0.09));
        assert!(far.gated && far.action.grip == -1.0, "{far:?}");
        // At the grasp pose: it closes.
        let mut g = field(&ep, 10);
        g.set_phase(5.0);
        let near = g.act(&obs_at([0.0, 0.0, 0.03], 0.0, 0.09));
        assert!(!near.gated && near.action.grip > 0.0, "{near:?}");
    }

    #[test]
    fn reference_is_reanchored_to_a_moved_cube() {
        let states: Vec<_> = (0..10)
            .map(|j| ([0.01 * j as f32, 0.0, 0.1], 0.0, 0.09, -1.0))
            .collect();
        let ep = episode(&states);
        let mut f = field(&ep, 20);
        // The cube moved by (0, 0.05): the reference moves with it.
        let mut o = obs_at([0.03, 0.05, 0.1], 0.0, 0.09);
        o.cube_pos = [0.0, 0.05, 0.025];
        let c = f.act(&o);
        assert!(close(c.distance, 0.0) && close(c.phase, 3.0), "{c:?}");
        // Turned by 90°: a quarter turn is the same cube, nothing changes.
        let mut g = field(&ep, 20);
        let mut o = obs_at([0.03, 0.0, 0.1], 0.0, 0.09);
        let h = std::f32::consts::FRAC_PI_4;
        o.cube_quat = [0.0, 0.0, h.sin(), h.cos()];
        let c = g.act(&o);
        assert!(c.distance < 1e-5, "{c:?}");
    }
}
