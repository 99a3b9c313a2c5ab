//! On-policy (DAgger-style) episodes with the velocity field as the expert.
//!
//! Episode (demo, k) starts from the demonstration's initial state (end effector at home, the
//! demo's cube) and perturbs it as the evaluation does: the cube re-placed at a fresh pose when a
//! trigger fires — half of the episodes at a fixed step uniform over the approach and the grasp,
//! the rest at one of the event triggers (pre-grasp, grasp, closing). The learner drives; with
//! probability β a step executes the field's action instead. Every visited state is recorded
//! with the field's action at that state as its label, whatever was executed, so the dataset
//! holds the states the policy really reaches, labelled by the expert. Everything is drawn from
//! `Rng(seed, Rollout, [demo id, k, 1])`.

use crate::eval::{Controller, Runner, Trigger, replacement_pose};
use crate::field::VelocityField;
use crate::rollout::demo_init;
use crate::sim::CubeLiftEnv;
use vfaug_protocol::episodes::{Episode, EpisodeId, Source};
use vfaug_protocol::{Action, Config, Domain, Rng};

/// The perturbation trigger of on-policy episode (demo, k).
fn draw_trigger(cfg: &Config, rng: &mut Rng) -> Trigger {
    if rng.unit() < 0.5 {
        // Up to the closing of a demonstration (the lift starts a few steps later).
        let latest = cfg.planner.t_grasp + 6;
        Trigger::Step(rng.up_to(latest))
    } else {
        let i = rng.up_to(2) as usize;
        Trigger::EVENTS[i]
    }
}

/// Runs on-policy episode k around `demo` with `learner` driving.
pub fn on_policy_episode(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    learner: &Controller,
    demo: &Episode,
    seed: u64,
    k: u32,
    beta: f32,
) -> Episode {
    let mut rng = Rng::for_item(seed, Domain::Rollout, &[demo.id.demo_id, k as u64, 1]);
    let trigger = draw_trigger(cfg, &mut rng);
    let init = demo_init(demo);
    let mut runner = Runner::new(cfg, env, learner, &init);
    let field = VelocityField::new(demo, cfg);
    let mut obs = env.reset(&init);
    let mut ep = Episode {
        id: EpisodeId {
            source: Source::Field,
            demo_id: demo.id.demo_id,
            k,
        },
        success: false,
        init: demo.init,
        obs: Vec::new(),
        actions: Vec::new(),
    };
    let mut fired = false;
    let mut held = 0;
    for step in 0..cfg.task.horizon {
        if !fired && crate::eval::fires(cfg, env, trigger, step) {
            fired = true;
            let (xy, yaw) = replacement_pose(cfg, env, &mut rng, None, None);
            env.teleport_cube(xy, yaw);
            obs = env.observe();
        }
        let label = field.act(&obs).action;
        let noise_ids = [demo.id.demo_id, k as u64, 2, step as u64];
        let own = runner.act(env, &obs, || {
            Rng::for_item(seed, Domain::Rollout, &noise_ids)
        });
        let expert = rng.unit() < beta as f64;
        let executed: Action = if expert { label } else { own };
        ep.obs.push(obs.to_array());
        ep.actions.push(label.to_array());
        obs = env.step(&executed);
        if env.success() {
            held += 1;
            if held >= cfg.field.hold_steps.max(1) {
                break;
            }
        }
    }
    ep.success = env.success();
    ep
}
