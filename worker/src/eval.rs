//! Evaluation episodes under object re-placement (the paper's Table I protocol).
//!
//! Episode i under trigger c draws everything from `Rng(seed, Eval, [c, i])` (c is the trigger's
//! code: the step itself for a fixed step t): the initial cube pose (the end effector starts at
//! home) and the pose the cube is teleported to when the trigger fires. Success: the cube lifted
//! by `success_lift` within the horizon.
//!
//! A teleport at a fixed step is confounded by the controller's speed: a controller that has
//! already closed the gripper on the cube is never really perturbed (the cube is pulled out of
//! its hand, or it already lifted). Each episode therefore records whether the cube was not yet
//! grasped at the teleport ("really perturbed": on the table, fingers not yet on it) and which
//! task phase the teleport landed in. Event triggers fire on what the controller does instead
//! of on the clock — the end effector first within 2 cm of the pre-grasp or the grasp pose, the
//! fingers starting to close — so a fast controller cannot dodge the test.
//!
//! The re-placed pose is either fresh (uniform over the cube's area, the paper's protocol) or at
//! a given distance from where the cube stands (the stress sweep), and the end effector may be
//! pushed by a given distance too. A re-placement that would put the cube into the gripper is
//! drawn again: the perturbed state is always physically consistent.

use crate::demos::{generate_demo_from, gripper_open_tol, keyframes};
use crate::field::VelocityField;
use crate::rollout::{clear_of, unit_vector};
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

/// When an evaluation episode's cube is re-placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Trigger {
    /// At a fixed control step.
    Step(u32),
    /// When the end effector first comes within [`TRIGGER_DISTANCE`] of the pre-grasp pose.
    PreGrasp,
    /// When it first comes within [`TRIGGER_DISTANCE`] of the grasp pose.
    Grasp,
    /// When the fingers start closing.
    Closing,
}

/// Distance to a keyframe at which an event trigger fires (m).
pub const TRIGGER_DISTANCE: f32 = 0.02;

const TRIGGER_BASE: u32 = 1 << 20;

impl Trigger {
    /// The event triggers.
    pub const EVENTS: [Trigger; 3] = [Trigger::PreGrasp, Trigger::Grasp, Trigger::Closing];

    /// Its code on the wire and in the random stream: the step itself, or above 2^20.
    pub fn code(self) -> u32 {
        match self {
            Trigger::Step(t) => t.min(TRIGGER_BASE - 1),
            Trigger::PreGrasp => TRIGGER_BASE,
            Trigger::Grasp => TRIGGER_BASE + 1,
            Trigger::Closing => TRIGGER_BASE + 2,
        }
    }

    /// From its code.
    pub fn from_code(c: u32) -> Option<Self> {
        match c {
            c if c < TRIGGER_BASE => Some(Trigger::Step(c)),
            c if c == TRIGGER_BASE => Some(Trigger::PreGrasp),
            c if c == TRIGGER_BASE + 1 => Some(Trigger::Grasp),
            c if c == TRIGGER_BASE + 2 => Some(Trigger::Closing),
            _ => None,
        }
    }

    /// Name in reports and results: `t=30`, `pre-grasp`, `grasp`, `closing`.
    pub fn name(self) -> String {
        match self {
            Trigger::Step(t) => format!("t={t}"),
            Trigger::PreGrasp => "pre-grasp".into(),
            Trigger::Grasp => "grasp".into(),
            Trigger::Closing => "closing".into(),
        }
    }

    /// Parses a name as [`Trigger::name`] writes it (a bare number is a step).
    pub fn parse(s: &str) -> Option<Self> {
        let s = s.trim();
        match s {
            "pre-grasp" | "pregrasp" => Some(Trigger::PreGrasp),
            "grasp" => Some(Trigger::Grasp),
            "closing" => Some(Trigger::Closing),
            _ => s
                .strip_prefix("t=")
                .unwrap_or(s)
                .parse::<u32>()
                .ok()
                .filter(|&t| t < TRIGGER_BASE)
                .map(Trigger::Step),
        }
    }
}

/// The perturbation of an evaluation episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perturbation {
    /// When it happens.
    pub trigger: Trigger,
    /// Distance the cube is moved from where it stands (m); `None`: a fresh pose anywhere in
    /// the cube's area (the paper's protocol).
    pub cube_distance: Option<f32>,
    /// Distance the end effector is pushed, in a random direction (m); 0 for none.
    pub push: f32,
}

impl Perturbation {
    /// Table I's perturbation: a fresh cube pose at step `t`.
    pub fn at_step(t: u32) -> Self {
        Self {
            trigger: Trigger::Step(t),
            cube_distance: None,
            push: 0.0,
        }
    }

    /// A fresh cube pose when `trigger` fires.
    pub fn on(trigger: Trigger) -> Self {
        Self {
            trigger,
            cube_distance: None,
            push: 0.0,
        }
    }
}

/// A cube pose to re-place the cube at, clear of the gripper where it stands: `first` if it is
/// clear (and, for a distance, in the cube's area), else candidates drawn from `rng`, up to 64.
pub fn replacement_pose(
    cfg: &Config,
    env: &CubeLiftEnv,
    rng: &mut Rng,
    distance: Option<f32>,
    first: Option<([f32; 2], f32)>,
) -> ([f32; 2], f32) {
    let c = &cfg.task.cube;
    let here = env.cube_pose().translation;
    let e = env.ee_pos();
    let z = 0.5 * c.size;
    let in_area = |xy: [f32; 2]| {
        (xy[0] - c.area_center[0]).abs() <= c.area_half[0] + 1e-6
            && (xy[1] - c.area_center[1]).abs() <= c.area_half[1] + 1e-6
    };
    let mut last = None;
    let mut cand = first;
    for _ in 0..64 {
        let (xy, yaw) = match cand.take() {
            Some(p) => p,
            None => {
                let (fresh, yaw) = sample_cube_pose(&cfg.task, rng);
                match distance {
                    None => (fresh, yaw),
                    Some(d) => {
                        let th = rng.uniform(-std::f32::consts::PI, std::f32::consts::PI);
                        ([here.x + d * th.cos(), here.y + d * th.sin()], yaw)
                    }
                }
            }
        };
        last = Some((xy, yaw));
        let ok_area = distance.is_none() || in_area(xy);
        if ok_area && clear_of(cfg, e.to_array(), env.ee_yaw(), [xy[0], xy[1], z], yaw) {
            return (xy, yaw);
        }
    }
    last.unwrap_or(([here.x, here.y], env.cube_yaw()))
}

/// Pushes the end effector by `d` in a random direction clear of the cube and the table.
fn push_ee(cfg: &Config, env: &mut CubeLiftEnv, rng: &mut Rng, d: f32) {
    let w = &cfg.task.workspace;
    let e = env.ee_pos();
    let cube = env.cube_pose().translation;
    for _ in 0..64 {
        let u = unit_vector(rng);
        let p = [
            (e.x + d * u[0]).clamp(w.min[0], w.max[0]),
            (e.y + d * u[1]).clamp(w.min[1], w.max[1]),
            (e.z + d * u[2]).clamp(w.min[2], w.max[2]),
        ];
        if clear_of(
            cfg,
            p,
            env.ee_yaw(),
            [cube.x, cube.y, cube.z],
            env.cube_yaw(),
        ) {
            env.teleport_ee(p, env.ee_yaw());
            return;
        }
    }
}

/// Whether `trigger` fires in the current state at `step`.
pub fn fires(cfg: &Config, env: &CubeLiftEnv, trigger: Trigger, step: u32) -> bool {
    let near = |grasp: bool| {
        let c = env.cube_pose().translation;
        let k = keyframes(cfg, [c.x, c.y], env.cube_yaw(), env.ee_yaw());
        let w = if grasp { k.grasp } else { k.pregrasp };
        let e = env.ee_pos();
        let d2 =
            (e.x as f64 - w[0]).powi(2) + (e.y as f64 - w[1]).powi(2) + (e.z as f64 - w[2]).powi(2);
        d2.sqrt() < TRIGGER_DISTANCE as f64
    };
    match trigger {
        Trigger::Step(t) => step == t,
        Trigger::PreGrasp => near(false),
        Trigger::Grasp => near(true),
        Trigger::Closing => {
            env.opening() < cfg.task.gripper.max_opening - gripper_open_tol()
                && env.cube_lift() <= 0.005
        }
    }
}

/// The cube is not yet grasped: on the table, and the fingers not yet on it.
fn not_grasped(cfg: &Config, env: &CubeLiftEnv, phase: Phase) -> bool {
    match phase {
        Phase::Approach | Phase::Descend => true,
        Phase::Grasp => env.opening() > cfg.task.cube.size + 0.002,
        Phase::Lifted | Phase::Finished => false,
    }
}

/// The result of one evaluation episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalOutcome {
    /// The cube was lifted within the horizon.
    pub success: bool,
    /// The teleport happened with the cube not yet grasped (on the table, fingers not on it).
    pub perturbed: bool,
    /// The phase the teleport landed in ([`Phase::Finished`]: it did not happen).
    pub phase: Phase,
    /// Control steps run.
    pub steps: u32,
    /// The control step at which the re-placement happened, if it did.
    pub fired_at: Option<u32>,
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

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    crate::math::norm3([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// Whether the cube moved by more than `margin` beyond what the end effector moved since
/// `last` (cube, end effector): it was re-placed, not carried or pushed.
fn jumped(
    last: Option<([f32; 3], [f32; 3])>,
    obs: &vfaug_protocol::Observation,
    margin: f32,
) -> bool {
    last.is_some_and(|(cube, ee)| dist(obs.cube_pos, cube) > dist(obs.ee_pos, ee) + margin)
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

/// A controller's per-episode state: observation history, the Diffusion Policy's action queue,
/// the scripted grasp or the field around a demonstration planned for the initial state.
pub struct Runner<'a> {
    ctrl: &'a Controller,
    live: Live,
}

impl std::fmt::Debug for Runner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner").finish_non_exhaustive()
    }
}

enum Live {
    Mlp(std::collections::VecDeque<Vec<f32>>),
    Dp {
        queue: std::collections::VecDeque<Action>,
        history: std::collections::VecDeque<Vec<f32>>,
        /// The cube's and the end effector's positions at the previous step.
        last: Option<([f32; 3], [f32; 3])>,
    },
    Expert(Expert),
}

/// A privileged controller of one episode: the scripted grasp, or the velocity field around a
/// demonstration planned for the episode's initial state (the expert that labels vfaug's data,
/// and what `vfaug eval --model scripted|field` runs).
pub enum Expert {
    /// The scripted grasp (reads the cube pose every step).
    Scripted(ScriptedGrasp),
    /// The field around the planned demonstration.
    Field(Box<VelocityField>),
}

impl std::fmt::Debug for Expert {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Expert::Scripted(_) => "Expert::Scripted",
            Expert::Field(_) => "Expert::Field",
        })
    }
}

impl Expert {
    /// The scripted grasp.
    pub fn scripted() -> Self {
        Expert::Scripted(ScriptedGrasp::new(ScriptedParams::default()))
    }

    /// The field around a demonstration planned for `init` (planning uses `env`: reset it
    /// afterwards); the scripted grasp where no demonstration succeeds, as in `vfaug eval`.
    pub fn field(cfg: &Config, env: &mut CubeLiftEnv, init: &InitialState) -> Self {
        match generate_demo_from(cfg, env, init) {
            Some(demo) => Expert::Field(Box::new(VelocityField::new(&demo, cfg))),
            None => Self::scripted(),
        }
    }

    /// The action at the current state.
    pub fn act(&mut self, env: &CubeLiftEnv, obs: &vfaug_protocol::Observation) -> Action {
        match self {
            Expert::Scripted(s) => s.act(env),
            Expert::Field(f) => f.act(obs).action,
        }
    }
}

impl<'a> Runner<'a> {
    /// A fresh episode of `ctrl` from `init` (the field plans its demonstration here, which
    /// uses `env`; reset it afterwards).
    pub fn new(
        cfg: &Config,
        env: &mut CubeLiftEnv,
        ctrl: &'a Controller,
        init: &InitialState,
    ) -> Self {
        let live = match ctrl {
            Controller::Mlp(_) => Live::Mlp(Default::default()),
            Controller::Dp(_) => Live::Dp {
                queue: Default::default(),
                history: Default::default(),
                last: None,
            },
            Controller::Scripted => Live::Expert(Expert::scripted()),
            Controller::Field => Live::Expert(Expert::field(cfg, env, init)),
        };
        Self { ctrl, live }
    }

    /// The controller's action at `obs`; `noise` gives the random stream of a Diffusion Policy
    /// plan, if one is made at this step.
    pub fn act(
        &mut self,
        env: &CubeLiftEnv,
        obs: &vfaug_protocol::Observation,
        noise: impl FnOnce() -> Rng,
    ) -> Action {
        match (&mut self.live, self.ctrl) {
            (Live::Mlp(history), Controller::Mlp(p)) => {
                push_history(history, obs, p.sidecar.mlp.obs_horizon.max(1));
                let flat: Vec<f32> = history.iter().flatten().copied().collect();
                let y = p.act_batch(&flat);
                Action::from_array(&[y[0], y[1], y[2], y[3], y[4]])
            }
            (
                Live::Dp {
                    queue,
                    history,
                    last,
                },
                Controller::Dp(p),
            ) => {
                let spec = p.spec();
                if spec.replan_jump > 0.0 {
                    if jumped(*last, obs, spec.replan_jump) {
                        queue.clear();
                        history.clear();
                    }
                    *last = Some((obs.cube_pos, obs.ee_pos));
                }
                push_history(history, obs, spec.obs_horizon);
                if queue.is_empty() {
                    let flat: Vec<f32> = history.iter().flatten().copied().collect();
                    let chunk = p.plan(&flat, noise().next_u64());
                    for row in chunk.chunks_exact(spec.act_dim).take(spec.action_horizon) {
                        queue.push_back(Action::from_array(&[
                            row[0], row[1], row[2], row[3], row[4],
                        ]));
                    }
                }
                queue.pop_front().unwrap_or_default()
            }
            (Live::Expert(e), _) => e.act(env, obs),
            _ => Action::default(),
        }
    }
}

/// One evaluation episode, stepped from outside: what [`eval_episode`] runs, a control step at a
/// time, for controllers that live elsewhere (a Python policy through `vfaug.CubeLiftEnv`).
/// Everything is drawn from `Rng(seed, Eval, [trigger code, index])` in the same order, so the
/// same controller gives the same episode, bit for bit.
#[derive(Debug)]
pub struct EvalEpisode {
    seed: u64,
    code: u32,
    index: u64,
    pert: Perturbation,
    rng: Rng,
    init: InitialState,
    fresh: ([f32; 2], f32),
    fired: bool,
    step: u32,
    horizon: u32,
    out: EvalOutcome,
    /// The observation after the last reset or step (the physics step returns it).
    last: vfaug_protocol::Observation,
}

impl EvalEpisode {
    /// Draws episode `index` under `pert`: the initial state and the fresh cube pose (the
    /// environment is not touched; [`Self::reset`] does that).
    pub fn new(cfg: &Config, seed: u64, pert: Perturbation, index: u64) -> Self {
        let code = pert.trigger.code();
        let mut rng = Rng::for_item(seed, Domain::Eval, &[code as u64, index]);
        let init = InitialState::sample_home(&cfg.task, &mut rng);
        // Drawn up front (the paper's protocol draws the fresh pose with the episode).
        let fresh = sample_cube_pose(&cfg.task, &mut rng);
        Self {
            seed,
            code,
            index,
            pert,
            rng,
            init,
            fresh,
            fired: false,
            step: 0,
            horizon: cfg.task.horizon,
            out: EvalOutcome {
                success: false,
                perturbed: false,
                phase: Phase::Finished,
                steps: 0,
                fired_at: None,
            },
            last: vfaug_protocol::Observation::default(),
        }
    }

    /// The episode's initial state (a controller that plans, the field, plans from it).
    pub fn init(&self) -> &InitialState {
        &self.init
    }

    /// Puts `env` in the initial state.
    pub fn reset(&mut self, env: &mut CubeLiftEnv) {
        self.last = env.reset(&self.init);
    }

    /// The observation the controller acts on at the current step, after the re-placement if
    /// the trigger fires now.
    pub fn observe(&mut self, cfg: &Config, env: &mut CubeLiftEnv) -> vfaug_protocol::Observation {
        if !self.fired && fires(cfg, env, self.pert.trigger, self.step) {
            self.fired = true;
            self.out.fired_at = Some(self.step);
            self.out.phase = phase_of(cfg, env);
            self.out.perturbed = not_grasped(cfg, env, self.out.phase);
            let first = self.pert.cube_distance.is_none().then_some(self.fresh);
            let (xy, yaw) =
                replacement_pose(cfg, env, &mut self.rng, self.pert.cube_distance, first);
            env.teleport_cube(xy, yaw);
            if self.pert.push > 0.0 {
                push_ee(cfg, env, &mut self.rng, self.pert.push);
            }
            self.last = env.observe();
        }
        self.last
    }

    /// The random stream of a Diffusion Policy plan made at the current step: seeded by the
    /// episode and the step.
    pub fn noise(&self) -> Rng {
        Rng::for_item(
            self.seed,
            Domain::Eval,
            &[self.code as u64, self.index, self.step as u64],
        )
    }

    /// Applies `action` for one control step; the next observation comes from
    /// [`Self::observe`]. Returns whether the episode is over (lifted, or the horizon).
    pub fn step(&mut self, env: &mut CubeLiftEnv, action: &Action) -> bool {
        self.last = env.step(action);
        self.step += 1;
        self.out.steps = self.step;
        if env.success() {
            self.out.success = true;
        }
        self.done()
    }

    /// The cube was lifted or the horizon reached.
    pub fn done(&self) -> bool {
        self.out.success || self.step >= self.horizon
    }

    /// Control steps run so far.
    pub fn steps(&self) -> u32 {
        self.step
    }

    /// What happened so far (final once [`Self::done`]).
    pub fn outcome(&self) -> EvalOutcome {
        self.out
    }
}

/// Runs evaluation episode `index` under perturbation `pert`.
pub fn eval_episode(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    ctrl: &Controller,
    seed: u64,
    pert: &Perturbation,
    index: u64,
) -> EvalOutcome {
    eval_episode_watched(cfg, env, ctrl, seed, pert, index, |_, _| {})
}

/// [`eval_episode`], handing every control step's observation (after a re-placement at that
/// step) and the action taken on it to `watch` — the trace of `vfaug eval --trace`.
pub fn eval_episode_watched(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    ctrl: &Controller,
    seed: u64,
    pert: &Perturbation,
    index: u64,
    mut watch: impl FnMut(&vfaug_protocol::Observation, &Action),
) -> EvalOutcome {
    let mut ep = EvalEpisode::new(cfg, seed, *pert, index);
    let mut runner = Runner::new(cfg, env, ctrl, ep.init());
    ep.reset(env);
    while !ep.done() {
        let obs = ep.observe(cfg, env);
        let a = runner.act(env, &obs, || ep.noise());
        watch(&obs, &a);
        ep.step(env, &a);
    }
    ep.outcome()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Diffusion Policy's re-plan trigger: a re-placed cube, not a carried or pushed one.
    #[test]
    fn a_replaced_cube_is_a_jump_a_carried_one_is_not() {
        let obs = |cube: [f32; 3], ee: [f32; 3]| vfaug_protocol::Observation {
            cube_pos: cube,
            ee_pos: ee,
            ..Default::default()
        };
        let before = Some(([0.0, 0.0, 0.025], [0.0, 0.0, 0.1]));
        // Re-placed 5 cm away while the gripper stood still.
        assert!(jumped(
            before,
            &obs([0.05, 0.0, 0.025], [0.0, 0.0, 0.1]),
            0.01
        ));
        // Carried 3 cm up with the gripper.
        assert!(!jumped(
            before,
            &obs([0.0, 0.0, 0.055], [0.0, 0.0, 0.13]),
            0.01
        ));
        // Pushed 5 mm by it.
        assert!(!jumped(
            before,
            &obs([0.005, 0.0, 0.025], [0.005, 0.0, 0.1]),
            0.01
        ));
        // The first step of an episode has nothing to compare with.
        assert!(!jumped(
            None,
            &obs([0.05, 0.0, 0.025], [0.0, 0.0, 0.1]),
            0.01
        ));
    }
}
