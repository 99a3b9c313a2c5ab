//! Evaluation episodes under object re-placement (the paper's Table I protocol).
//!
//! Episode i at perturbation step t draws everything from `Rng(seed, Eval, [t, i])`: the initial
//! cube pose (the end effector starts at home) and the fresh pose the cube is teleported to at
//! control step t. Success: the cube lifted by `success_lift` within the horizon.
//!
//! A teleport at a fixed step is confounded by the controller's speed: a controller that has
//! already closed the gripper is never really perturbed (the cube is pulled out of its hand, or it
//! already lifted). Each episode therefore records whether the gripper was still open and the
//! cube on the table at the teleport ("perturbed before the grasp") and which task phase the
//! teleport landed in.

use crate::demos::{generate_demo_from, gripper_open_tol};
use crate::field::VelocityField;
use crate::scripted::{ScriptedGrasp, ScriptedParams, grasp_height};
use crate::sim::{CubeLiftEnv, InitialState, sample_cube_pose};
use vfaug_policy::{DpPolicy, MlpPolicy};
use vfaug_protocol::{Action, Config, Domain, Rng};

/// What controls the robot in an evaluation.
#[derive(Debug)]
pub enum Controller {
    /// A trained MLP policy.
    Mlp(Box<MlpPolicy>),
    /// A trained Diffusion Policy: plans an action chunk from the last observations, executes
    /// its first `action_horizon` actions, plans again.
    Dp(Box<DpPolicy>),
    /// The scripted grasp (privileged: it reads the cube pose every step).
    Scripted,
    /// The velocity field around a demonstration planned for the initial cube pose.
    Field,
}

/// The task phase a teleport landed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Phase {
    /// Above the pre-grasp height, gripper open.
    Approach = 0,
    /// Below it, gripper open.
    Descend = 1,
    /// The gripper closing or closed with the cube between its jaws, cube on the table.
    Grasp = 2,
    /// The cube lifted off the table.
    Lifted = 3,
    /// The episode had already succeeded: no re-placement happened.
    Finished = 4,
}

impl Phase {
    /// From its code.
    pub fn from_u8(x: u8) -> Self {
        match x {
            0 => Self::Approach,
            1 => Self::Descend,
            2 => Self::Grasp,
            3 => Self::Lifted,
            _ => Self::Finished,
        }
    }
    /// Name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Approach => "approach",
            Self::Descend => "descend",
            Self::Grasp => "grasp",
            Self::Lifted => "lifted",
            Self::Finished => "finished",
        }
    }
}

/// The result of one evaluation episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalOutcome {
    /// The cube was lifted within the horizon.
    pub success: bool,
    /// The teleport happened with the gripper open and the cube on the table.
    pub perturbed: bool,
    /// The phase the teleport landed in.
    pub phase: Phase,
    /// Control steps run.
    pub steps: u32,
}

/// The cube stands between the jaws: under the palm within half an edge horizontally, and the
/// palm no higher above the cube's centre than half an edge plus 1 cm.
fn cube_in_jaws(cfg: &Config, env: &CubeLiftEnv) -> bool {
    let c = env.cube_pose().translation;
    let e = env.ee_pos();
    let half = 0.5 * cfg.task.cube.size;
    let (dx, dy) = (c.x - e.x, c.y - e.y);
    (dx * dx + dy * dy).sqrt() <= half && e.z - c.z <= half + 0.01
}

fn phase_of(cfg: &Config, env: &CubeLiftEnv) -> Phase {
    // A partly closed gripper away from the cube is not grasping anything (a policy's gripper
    // output is rarely exactly "open"): only closing around the cube counts as the grasp.
    if env.cube_lift() > 0.005 {
        Phase::Lifted
    } else if env.opening() < cfg.task.gripper.max_opening - gripper_open_tol()
        && cube_in_jaws(cfg, env)
    {
        Phase::Grasp
    } else if env.ee_pos().z > grasp_height(&cfg.task) + 0.5 * cfg.planner.pregrasp_above {
        Phase::Approach
    } else {
        Phase::Descend
    }
}

/// Appends `obs` to a policy's observation history of `horizon` entries, padding it at the
/// episode start by repeating the first observation (as training does).
fn push_history(
    history: &mut std::collections::VecDeque<Vec<f32>>,
    obs: &vfaug_protocol::Observation,
    horizon: usize,
) {
    let o = obs.to_array().to_vec();
    while history.len() < horizon {
        history.push_back(o.clone());
    }
    history.push_back(o);
    while history.len() > horizon {
        history.pop_front();
    }
}

/// Runs evaluation episode `index` with the cube re-placed at control step `t`.
pub fn eval_episode(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    ctrl: &Controller,
    seed: u64,
    t: u32,
    index: u64,
) -> EvalOutcome {
    let mut rng = Rng::for_item(seed, Domain::Eval, &[t as u64, index]);
    let init = InitialState::sample_home(&cfg.task, &mut rng);
    let (new_xy, new_yaw) = sample_cube_pose(&cfg.task, &mut rng);
    enum Live {
        Mlp(std::collections::VecDeque<Vec<f32>>),
        Dp {
            queue: std::collections::VecDeque<Action>,
            history: std::collections::VecDeque<Vec<f32>>,
        },
        Scripted(ScriptedGrasp),
        Field(Box<VelocityField>),
    }
    let mut live = match ctrl {
        Controller::Mlp(_) => Live::Mlp(Default::default()),
        Controller::Dp(_) => Live::Dp {
            queue: Default::default(),
            history: Default::default(),
        },
        Controller::Scripted => Live::Scripted(ScriptedGrasp::new(ScriptedParams::default())),
        Controller::Field => match generate_demo_from(cfg, env, &init) {
            Some(demo) => Live::Field(Box::new(VelocityField::new(&demo, &cfg.field, &cfg.task))),
            None => Live::Scripted(ScriptedGrasp::new(ScriptedParams::default())),
        },
    };
    let mut obs = env.reset(&init);
    let mut out = EvalOutcome {
        success: false,
        perturbed: false,
        phase: Phase::Finished,
        steps: 0,
    };
    for step in 0..cfg.task.horizon {
        if step == t {
            out.phase = phase_of(cfg, env);
            out.perturbed = matches!(out.phase, Phase::Approach | Phase::Descend);
            env.teleport_cube(new_xy, new_yaw);
            obs = env.observe();
        }
        let a: Action = match (&mut live, ctrl) {
            (Live::Mlp(history), Controller::Mlp(p)) => {
                push_history(history, &obs, p.sidecar.mlp.obs_horizon.max(1));
                let flat: Vec<f32> = history.iter().flatten().copied().collect();
                let y = p.act_batch(&flat);
                Action::from_array(&[y[0], y[1], y[2], y[3], y[4]])
            }
            (Live::Dp { queue, history }, Controller::Dp(p)) => {
                let spec = p.spec();
                push_history(history, &obs, spec.obs_horizon);
                if queue.is_empty() {
                    let flat: Vec<f32> = history.iter().flatten().copied().collect();
                    // Each plan's starting noise is seeded by the episode and the step.
                    let noise = Rng::for_item(seed, Domain::Eval, &[t as u64, index, step as u64])
                        .next_u64();
                    let chunk = p.plan(&flat, noise);
                    for row in chunk.chunks_exact(spec.act_dim).take(spec.action_horizon) {
                        queue.push_back(Action::from_array(&[
                            row[0], row[1], row[2], row[3], row[4],
                        ]));
                    }
                }
                queue.pop_front().unwrap_or_default()
            }
            (Live::Scripted(s), _) => s.act(env),
            (Live::Field(f), _) => f.act(&obs).action,
            _ => Action::default(),
        };
        obs = env.step(&a);
        out.steps = step + 1;
        if env.success() {
            out.success = true;
            break;
        }
    }
    out
}
