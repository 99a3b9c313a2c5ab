//! A scripted (non-learned) grasp controller: align above the cube, descend, close, lift.
//!
//! It reads the privileged cube pose from the environment and exists to test the physics: if this
//! controller cannot lift the cube every time, nothing learned on top of the simulator can.

use crate::math::{closest_quarter_turn, wrap_pi};
use crate::sim::CubeLiftEnv;
use rapier3d::math::Vector;
use vfaug_protocol::{Action, TaskConfig};

/// Phases of the scripted grasp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Move above the cube and turn to its yaw.
    Align,
    /// Descend to the grasp height.
    Descend,
    /// Close the fingers and wait for the squeeze.
    Close,
    /// Lift the cube.
    Lift,
}

/// The scripted controller's tunables.
#[derive(Debug, Clone, Copy)]
pub struct ScriptedParams {
    /// Height of the pre-grasp pose above the grasp height (m).
    pub pregrasp_above: f32,
    /// Position tolerance to leave a phase (m).
    pub pos_tol: f32,
    /// Yaw tolerance to leave alignment (rad).
    pub yaw_tol: f32,
    /// Control steps to hold while closing.
    pub close_steps: u32,
    /// Target height of the lift (m, end-effector z).
    pub lift_z: f32,
}

impl Default for ScriptedParams {
    fn default() -> Self {
        Self {
            pregrasp_above: 0.08,
            pos_tol: 0.002,
            yaw_tol: 1.0f32.to_radians(),
            close_steps: 12,
            lift_z: 0.25,
        }
    }
}

/// The scripted controller state.
#[derive(Debug, Clone)]
pub struct ScriptedGrasp {
    params: ScriptedParams,
    phase: Phase,
    closed_for: u32,
}

/// The end-effector height at which the fingers straddle the cube's centre, kept at least 1 cm
/// above the workspace floor so a small overshoot of the grasp is not frozen on the clip.
pub fn grasp_height(cfg: &TaskConfig) -> f32 {
    (0.5 * cfg.cube.size).max(cfg.workspace.min[2] + 0.01)
}

impl ScriptedGrasp {
    /// A controller at the start of its script.
    pub fn new(params: ScriptedParams) -> Self {
        Self {
            params,
            phase: Phase::Align,
            closed_for: 0,
        }
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The next action for the environment's current state.
    pub fn act(&mut self, env: &CubeLiftEnv) -> Action {
        let p = self.params;
        let ee = env.ee_pos();
        let cube = env.cube_pose().translation;
        let grasp_z = grasp_height(env.config());
        let yaw_goal = closest_quarter_turn(env.cube_yaw(), env.ee_yaw());
        let dyaw = wrap_pi(yaw_goal - env.ee_yaw());
        let above = Vector::new(cube.x, cube.y, grasp_z + p.pregrasp_above);
        let at = Vector::new(cube.x, cube.y, grasp_z);
        let (goal, grip, turn) = loop {
            match self.phase {
                Phase::Align => {
                    if (above - ee).length() < p.pos_tol && dyaw.abs() < p.yaw_tol {
                        self.phase = Phase::Descend;
                        continue;
                    }
                    break (above, -1.0, dyaw);
                }
                Phase::Descend => {
                    if (at - ee).length() < p.pos_tol {
                        self.phase = Phase::Close;
                        continue;
                    }
                    // Keep tracking the cube in xy while descending.
                    break (at, -1.0, dyaw);
                }
                Phase::Close => {
                    if self.closed_for >= p.close_steps {
                        self.phase = Phase::Lift;
                        continue;
                    }
                    self.closed_for += 1;
                    break (ee, 1.0, 0.0);
                }
                Phase::Lift => break (Vector::new(ee.x, ee.y, p.lift_z), 1.0, 0.0),
            }
        };
        Action {
            delta_pos: (goal - ee).to_array(),
            delta_yaw: turn,
            grip,
        }
    }
}

/// What one scripted episode measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeStats {
    /// The cube was lifted by `success_lift`.
    pub success: bool,
    /// Control steps run.
    pub steps: u32,
    /// Largest displacement of the cube in the palm frame during the lift (m).
    pub max_slip: f32,
    /// Deepest finger–cube interpenetration at any control step (m).
    pub max_penetration: f32,
    /// Hash of the final state.
    pub state_hash: u64,
}

/// Control steps the lifted cube is held at the top before an episode ends early.
pub const HOLD_STEPS: u32 = 10;

/// Runs the scripted grasp from the environment's current state until the cube has been held at
/// the top for [`HOLD_STEPS`], or the horizon.
pub fn run_scripted(env: &mut CubeLiftEnv, params: ScriptedParams) -> EpisodeStats {
    let mut ctrl = ScriptedGrasp::new(params);
    let horizon = env.config().horizon;
    let mut lift_ref: Option<Vector> = None;
    let mut max_slip = 0.0f32;
    let mut held = 0;
    while env.step_count() < horizon {
        let a = ctrl.act(env);
        env.step(&a);
        if ctrl.phase() == Phase::Lift {
            let rel = env
                .palm_pose()
                .inverse_transform_point(env.cube_pose().translation);
            let r0 = *lift_ref.get_or_insert(rel);
            max_slip = max_slip.max((rel - r0).length());
            let at_top = env.ee_pos().z >= params.lift_z - 1e-3;
            held = if at_top && env.success() { held + 1 } else { 0 };
            if held >= HOLD_STEPS {
                break;
            }
        }
    }
    EpisodeStats {
        success: env.success(),
        steps: env.step_count(),
        max_slip,
        max_penetration: env.max_penetration(),
        state_hash: env.state_hash(),
    }
}
