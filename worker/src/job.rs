//! Units of work: what a worker (a pool process or the in-process executor) computes for one item.
//!
//! A job is a numbered sequence of items. Item `i` of a demonstration job is demo id `i`; item
//! `i` of a rollout job is rollout k = i / n around demonstration i mod n (n demonstrations), so
//! every demonstration gets its k-th rollout before any gets its (k+1)-th. Every item's result
//! depends only on (config, seed, job, i), which is what makes the dataset independent of the
//! worker count and of the fault schedule.

use crate::CubeLiftEnv;
use crate::demos::{demo_episode_id, generate_demo_watched};
use crate::eval::{Controller, EvalOutcome, Perturbation, eval_episode};
use crate::onpolicy::on_policy_episode;
use crate::rollout::{StartKind, lift_step, rollout_from, start_step_of};
use crate::sim::Snapshot;
use crate::starts::{self, Starts};
use vfaug_protocol::Config;
use vfaug_protocol::Strategy;
use vfaug_protocol::episodes::{Episode, EpisodeId, FailReason, Source};

/// What a job computes.
#[derive(Debug, Clone, PartialEq)]
pub enum JobKind {
    /// Planned demonstrations; `random_start` for the "rnd" baseline.
    Demos {
        /// Start uniform in the workspace instead of the home pose.
        random_start: bool,
    },
    /// Velocity-field rollouts around these demonstrations.
    Rollouts {
        /// The reference demonstrations, in canonical order.
        demos: Vec<Episode>,
    },
    /// Evaluation episodes: item i is episode i under `perturbation`.
    Eval {
        /// What controls the robot.
        controller: EvalSpec,
        /// When and how the cube (and the end effector) are moved.
        perturbation: Perturbation,
    },
    /// On-policy (DAgger) episodes around these demonstrations: item i is episode k = i / n
    /// from demonstration i mod n's initial state, the policy `model` driving with the field
    /// executed instead with probability `beta`, every visited state labelled by the field.
    OnPolicy {
        /// The reference demonstrations, in canonical order.
        demos: Vec<Episode>,
        /// The learner's checkpoint directory.
        model: std::path::PathBuf,
        /// Probability of executing the field's action at a step.
        beta: f32,
    },
}

/// The controller of an evaluation job.
#[derive(Debug, Clone, PartialEq)]
pub enum EvalSpec {
    /// A trained policy's checkpoint directory (MLP or Diffusion Policy).
    Model(std::path::PathBuf),
    /// The scripted grasp.
    Scripted,
    /// The velocity field around a demonstration planned for the initial cube.
    Field,
}

/// Why an item could not be computed at all (as opposed to an episode that failed, which is an
/// outcome: [`FailReason`]).
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// The policy's checkpoint could not be loaded.
    #[error(transparent)]
    Policy(#[from] vfaug_policy::PolicyError),
    /// The checkpoint is of another task's dimensions.
    #[error("{path}: a policy of {got:?} (observation, action) floats; this task has {want:?}")]
    Dims {
        /// The checkpoint.
        path: std::path::PathBuf,
        /// Its (observation, action) dimensions.
        got: (usize, usize),
        /// This task's.
        want: (usize, usize),
    },
}

/// What a worker keeps between items: the loaded policies and the demonstrations' states at
/// rollout starts.
#[derive(Debug, Default)]
pub struct Cache {
    policies: std::collections::HashMap<std::path::PathBuf, std::rc::Rc<Controller>>,
    /// Demonstration states at rollout starts ([`crate::starts`]).
    pub starts: Starts,
    /// The lift steps of the demonstrations this process has run: where the next one's
    /// snapshots are taken ([`LiftSeen`]).
    lifts: LiftSeen,
}

impl Cache {
    /// A cache whose start store is `starts`.
    pub fn with_starts(starts: Starts) -> Self {
        Self {
            policies: Default::default(),
            starts,
            lifts: LiftSeen::default(),
        }
    }

    /// The controller of `spec`, loaded once.
    pub fn controller(&mut self, spec: &EvalSpec) -> Result<std::rc::Rc<Controller>, JobError> {
        let key = match spec {
            EvalSpec::Model(p) => p.clone(),
            EvalSpec::Scripted => "<scripted>".into(),
            EvalSpec::Field => "<field>".into(),
        };
        if let Some(c) = self.policies.get(&key) {
            return Ok(c.clone());
        }
        let c = match spec {
            EvalSpec::Model(p) => {
                let policy = vfaug_policy::Policy::load(p, vfaug_protocol::LAYOUT_VERSION)?;
                let want = (
                    vfaug_protocol::layout::OBS_DIM,
                    vfaug_protocol::layout::ACTION_DIM,
                );
                if policy.dims() != want {
                    return Err(JobError::Dims {
                        path: p.clone(),
                        got: policy.dims(),
                        want,
                    });
                }
                match policy {
                    vfaug_policy::Policy::Mlp(m) => Controller::Mlp(m),
                    vfaug_policy::Policy::Dp(d) => Controller::Dp(d),
                }
            }
            EvalSpec::Scripted => Controller::Scripted,
            EvalSpec::Field => Controller::Field,
        };
        let c = std::rc::Rc::new(c);
        self.policies.insert(key, c.clone());
        Ok(c)
    }
}

/// The result of one item.
#[derive(Debug, Clone, PartialEq)]
pub struct ItemResult {
    /// The item's index in its job.
    pub index: u64,
    /// The episode's identity.
    pub id: EpisodeId,
    /// The successful episode, to be kept; or why it is not kept.
    pub outcome: Result<Episode, FailReason>,
    /// Wall time spent planning (ms; demonstrations only). Reported, never written to a file.
    pub plan_ms: f64,
    /// For rollouts: how the start was drawn and how the distance to τ evolved.
    pub rollout: Option<RolloutInfo>,
    /// For evaluation episodes: what happened.
    pub eval: Option<EvalOutcome>,
}

/// Reporting details of a rollout (not part of the dataset).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RolloutInfo {
    /// The start was uniform in the workspace (else around τ).
    pub uniform: bool,
    /// Distance to τ at the start and after 10, 20 and 40 steps (m).
    pub distance: [f32; 4],
}

/// The episode id item `index` of `kind` will have (known before running it).
pub fn item_id(kind: &JobKind, index: u64) -> EpisodeId {
    match kind {
        JobKind::Demos { random_start } => demo_episode_id(index, *random_start),
        JobKind::Rollouts { demos } | JobKind::OnPolicy { demos, .. } => {
            let n = demos.len().max(1) as u64;
            EpisodeId {
                source: Source::Field,
                demo_id: demos[(index % n) as usize].id.demo_id,
                k: (index / n) as u32,
            }
        }
        // Evaluation episodes are numbered by index; they are never written to a dataset.
        JobKind::Eval { perturbation, .. } => EpisodeId {
            source: Source::Demo,
            demo_id: index,
            k: perturbation.trigger.code(),
        },
    }
}

/// How far from `planner.t_grasp` the object strategy's snapshots expect a demonstration's lift
/// step before this process has seen one.
const LIFT_WINDOW: u32 = 4;

/// The lift steps (`j_lift`) of the demonstrations this process has run, smallest and
/// largest: the object strategy's guess at the next demonstration's.
///
/// Why: the object strategy's start step is a share of the demonstration's lift step, known only
/// once it has run, so the demonstration is snapshotted at every step its rollouts start from for
/// each lift step it might have. A fixed window of ±[`LIFT_WINDOW`] took 19 copies of the
/// physics a demonstration to keep 4 (3,764 for the default job's 743 starts; with their drops
/// about 1 % of its time, docs/generation-speed.md), while every demonstration of the default job
/// lifts 2 steps after `t_grasp`. A lift outside the range leaves its starts unsaved (those
/// rollouts replay to them: the same bits) and widens the range. The range is a process's, over
/// every configuration it runs: a second configuration's lifts only widen it (more copies, the
/// same results).
#[derive(Debug, Default, Clone, Copy)]
struct LiftSeen(Option<(u32, u32)>);

impl LiftSeen {
    /// The lift steps to snapshot for.
    fn window(&self, cfg: &Config) -> (u32, u32) {
        let t = cfg.planner.t_grasp;
        self.0
            .unwrap_or((t.saturating_sub(LIFT_WINDOW), t + LIFT_WINDOW))
    }

    fn note(&mut self, lift: u32) {
        let (lo, hi) = self.0.unwrap_or((lift, lift));
        self.0 = Some((lo.min(lift), hi.max(lift)));
    }
}

/// The steps at which demonstration `index` is snapshotted for its rollouts of rounds
/// `0..rounds`, for a lift step in `lifts` (the object strategy's; the others do not depend on
/// it). A lift step outside leaves a start unsaved, and that rollout replays to it (the same
/// bits). Every step was kept before: a full copy of the physics each control step, 6 % of the
/// main job (docs/generation-speed.md).
fn snapshot_steps(
    cfg: &Config,
    index: u64,
    seed: u64,
    rounds: u32,
    lifts: (u32, u32),
) -> std::collections::BTreeSet<usize> {
    let at = |k: u32, lift: u32| start_step_of(cfg, index, seed, k, || lift) as usize;
    if cfg.field.strategy != Strategy::Object {
        return (0..rounds).map(|k| at(k, 0)).collect();
    }
    let (lo, hi) = lifts;
    // The start step grows with the lift step, so the window's ends bound it.
    (0..rounds).flat_map(|k| at(k, lo)..=at(k, hi)).collect()
}

/// Puts into `starts` the states of `demo` (saved before each listed step) at which its
/// rollouts of rounds `0..rounds` start.
fn save_starts(
    cfg: &Config,
    starts: &mut Starts,
    demo: &Episode,
    seed: u64,
    rounds: u32,
    j_lift: u32,
    saved: &[(usize, Snapshot)],
) {
    let key = starts::key(cfg, demo);
    let mut done = std::collections::BTreeSet::new();
    for k in 0..rounds {
        let j = start_step_of(cfg, demo.id.demo_id, seed, k, || j_lift) as usize;
        if j == 0 || !done.insert(j) {
            continue;
        }
        if let Some((_, s)) = saved.iter().find(|(t, _)| *t == j) {
            starts.put(key, j as u32, s);
        }
    }
}

/// Computes item `index` of a job.
pub fn run_item(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    cache: &mut Cache,
    seed: u64,
    kind: &JobKind,
    index: u64,
) -> Result<ItemResult, JobError> {
    let id = item_id(kind, index);
    let mut plan_ms = 0.0;
    let mut info = None;
    let mut eval = None;
    let outcome = match kind {
        JobKind::Eval {
            controller,
            perturbation,
        } => {
            let c = cache.controller(controller)?;
            let o = eval_episode(cfg, env, &c, seed, perturbation, index);
            eval = Some(o);
            if o.success {
                Ok(Episode {
                    id,
                    success: true,
                    init: [0.0; 8],
                    obs: Vec::new(),
                    actions: Vec::new(),
                })
            } else {
                Err(FailReason::Execution)
            }
        }
        JobKind::Demos { random_start } => {
            // The rollouts around a home-pose demonstration start from its world at steps
            // known now; snapshot it there as it runs, and pick afterwards.
            let rounds = if *random_start || !cache.starts.keeps() {
                0
            } else {
                starts::rounds(cfg)
            };
            let wanted = snapshot_steps(cfg, index, seed, rounds, cache.lifts.window(cfg));
            let mut saved: Vec<(usize, Snapshot)> = Vec::new();
            let mut watch = |t: usize, env: &CubeLiftEnv| {
                if t > 0 && wanted.contains(&t) {
                    saved.push((t, env.snapshot()));
                }
            };
            let out = generate_demo_watched(cfg, env, seed, index, *random_start, &mut watch);
            cache.starts.stats.copied += saved.len() as u64;
            plan_ms = out.plan_ms;
            match out.result {
                Err(_) => Err(FailReason::Plan),
                Ok(ep) if ep.success => {
                    if rounds > 0 {
                        let j_lift = lift_step(&ep);
                        cache.lifts.note(j_lift);
                        save_starts(cfg, &mut cache.starts, &ep, seed, rounds, j_lift, &saved);
                    }
                    Ok(ep)
                }
                Ok(_) => Err(FailReason::Execution),
            }
        }
        JobKind::Rollouts { demos } => {
            let n = demos.len() as u64;
            let demo = &demos[(index % n) as usize];
            let r = rollout_from(cfg, env, &mut cache.starts, demo, seed, (index / n) as u32);
            let at = |t: usize| {
                r.distance
                    .get(t)
                    .or(r.distance.last())
                    .copied()
                    .unwrap_or(0.0)
            };
            info = Some(RolloutInfo {
                uniform: r.start.kind == StartKind::Uniform,
                distance: [at(0), at(10), at(20), at(40)],
            });
            if r.episode.success {
                Ok(r.episode)
            } else {
                Err(FailReason::Execution)
            }
        }
        JobKind::OnPolicy { demos, model, beta } => {
            let n = demos.len() as u64;
            let demo = &demos[(index % n) as usize];
            let c = cache.controller(&EvalSpec::Model(model.clone()))?;
            // Every visited state carries the expert's label, success or not: all are kept.
            Ok(on_policy_episode(
                cfg,
                env,
                &c,
                demo,
                seed,
                (index / n) as u32,
                *beta,
            ))
        }
    };
    Ok(ItemResult {
        index,
        id,
        outcome,
        plan_ms,
        rollout: info,
        eval,
    })
}
