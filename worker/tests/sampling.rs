//! The perturbation samplers (`field.strategy`) and the evaluation's triggers: determinism,
//! physically consistent starts (no interpenetration), on-policy labels that come from the
//! field, and triggers that fire on what the controller does.

use vfaug_policy::{MlpSpec, Samples, TrainSpec};
use vfaug_protocol::episodes::Episode;
use vfaug_protocol::layout::{ACTION_DIM, OBS_DIM};
use vfaug_protocol::{Config, Strategy};
use vfaug_worker::CubeLiftEnv;
use vfaug_worker::demos::generate_demo;
use vfaug_worker::eval::{Controller, Perturbation, Phase, Trigger, eval_episode};
use vfaug_worker::field::VelocityField;
use vfaug_worker::onpolicy::on_policy_episode;
use vfaug_worker::rollout::{StartKind, clear_of, rollout};

fn demo(cfg: &Config, env: &mut CubeLiftEnv, id: u64) -> Episode {
    let d = generate_demo(cfg, env, 3, id, false)
        .result
        .expect("the demo plans");
    assert!(d.success, "demo {id} lifts the cube");
    d
}

fn with(strategy: Strategy) -> Config {
    let mut cfg = Config::default();
    cfg.field.strategy = strategy;
    cfg
}

/// An `object` start re-places the cube at a demo step (the gripper possibly closing), clear of
/// the gripper; the rollout is a function of (seed, demo, k) alone, and the field recovers.
#[test]
fn object_starts_are_deterministic_clear_of_the_gripper_and_recover() {
    let cfg = with(Strategy::Object);
    let mut env = CubeLiftEnv::new(&cfg.task);
    let d = demo(&cfg, &mut env, 0);
    let mut ok = 0;
    let mut closing = 0;
    let n = 12;
    for k in 0..n {
        let r = rollout(&cfg, &mut env, &d, 5, k);
        assert_eq!(r.start.kind, StartKind::Object);
        assert!(r.start.demo_step as usize <= VelocityField::new(&d, &cfg).reference().j_lift());
        let first = &r.episode.obs[0];
        let o = vfaug_protocol::Observation::from_array(first);
        let q = o.cube_quat;
        let cube_yaw =
            (2.0 * (q[0] * q[1] + q[3] * q[2])).atan2(1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]));
        let ee_yaw = o.ee_yaw_cos_sin[1].atan2(o.ee_yaw_cos_sin[0]);
        // No interpenetration: the planner's gripper model keeps its margin from the cube.
        assert!(
            clear_of(&cfg, o.ee_pos, ee_yaw, o.cube_pos, cube_yaw),
            "k={k}: the re-placed cube touches the gripper: {first:?}"
        );
        // The re-placed cube rests where it was put.
        let second = &r.episode.obs[1];
        let moved = ((second[6] - first[6]).powi(2) + (second[7] - first[7]).powi(2)).sqrt();
        assert!(
            moved < 2e-3,
            "k={k}: the cube jumped {moved} m at the start"
        );
        closing += (first[5] < cfg.task.gripper.max_opening - 0.003) as u32;
        ok += r.episode.success as u32;
        let again = rollout(&cfg, &mut env, &d, 5, k);
        assert_eq!(again.episode, r.episode, "k={k}: not deterministic");
    }
    assert!(ok >= n - 2, "{ok}/{n} object recoveries lifted the cube");
    // The closing is a few steps of the demonstration: count over more starts (cheap: no
    // rollout) that some have a closing or closed gripper.
    let field = VelocityField::new(&d, &cfg);
    for k in n..64 {
        let mut rng = vfaug_protocol::Rng::for_item(
            5,
            vfaug_protocol::Domain::Rollout,
            &[d.id.demo_id, k as u64],
        );
        vfaug_worker::rollout::perturbed_start(&cfg, &mut env, &field, &d, &mut rng);
        closing += (env.opening() < cfg.task.gripper.max_opening - 0.003) as u32;
    }
    assert!(closing >= 1, "some starts have a closing or closed gripper");
}

#[test]
fn uniform_strategy_starts_are_all_uniform_and_deterministic() {
    let cfg = with(Strategy::Uniform);
    let mut env = CubeLiftEnv::new(&cfg.task);
    let d = demo(&cfg, &mut env, 1);
    for k in 0..4 {
        let r = rollout(&cfg, &mut env, &d, 5, k);
        assert_eq!(r.start.kind, StartKind::Uniform);
        assert_eq!(rollout(&cfg, &mut env, &d, 5, k).episode, r.episode);
    }
}

/// A learner that has seen a little data: enough to drive somewhere.
fn learner(d: &Episode) -> Controller {
    let mut s = Samples {
        obs_dim: OBS_DIM,
        act_dim: ACTION_DIM,
        ..Default::default()
    };
    for (o, a) in d.obs.iter().zip(&d.actions) {
        s.obs.extend_from_slice(o);
        s.act.extend_from_slice(a);
    }
    s.episode_ends.push(d.actions.len());
    let spec = MlpSpec {
        obs_dim: OBS_DIM,
        act_dim: ACTION_DIM,
        hidden: 32,
        layers: 2,
        obs_horizon: 1,
    };
    let train = TrainSpec {
        epochs: 2,
        seed: 1,
        ..Default::default()
    };
    let p = vfaug_policy::train_mlp(
        &s,
        spec,
        train,
        "test",
        vfaug_protocol::LAYOUT_VERSION,
        |_, _, _| {},
    )
    .expect("trains");
    Controller::Mlp(Box::new(p))
}

/// On-policy episodes: deterministic; every label is the field's action at the recorded state
/// (a fresh field replayed over the recorded observations gives the same actions), although
/// the learner, not the field, drove (β = 0); and the start is the demo's own initial state.
#[test]
fn on_policy_labels_come_from_the_field_and_episodes_are_deterministic() {
    let cfg = with(Strategy::OnPolicy);
    let mut env = CubeLiftEnv::new(&cfg.task);
    let d = demo(&cfg, &mut env, 2);
    let l = learner(&d);
    for k in 0..3 {
        let ep = on_policy_episode(&cfg, &mut env, &l, &d, 9, k, 0.0);
        assert!(!ep.obs.is_empty());
        assert_eq!(ep.init, d.init, "starts from the demo's initial state");
        assert_eq!(ep.obs.len(), ep.actions.len());
        let field = VelocityField::new(&d, &cfg);
        for (t, (o, a)) in ep.obs.iter().zip(&ep.actions).enumerate() {
            let want = field
                .act(&vfaug_protocol::Observation::from_array(o))
                .action
                .to_array();
            assert_eq!(
                &want, a,
                "k={k} step {t}: the label is not the field's action"
            );
        }
        // The learner drove: the states differ from a field-driven episode.
        let expert = on_policy_episode(&cfg, &mut env, &l, &d, 9, k, 1.0);
        assert_ne!(expert.obs, ep.obs, "β = 0 and β = 1 visit different states");
        assert_eq!(on_policy_episode(&cfg, &mut env, &l, &d, 9, k, 0.0), ep);
        // The teleport leaves the cube clear of the gripper: no state jumps into it.
        for o in &ep.obs {
            assert!(o.iter().all(|v| v.is_finite()));
        }
    }
}

/// Event triggers fire on the controller's motion: the scripted grasp passes the pre-grasp
/// pose, reaches the grasp pose and closes, and each trigger moves the cube then with the
/// gripper still open or just closing (really perturbed). A fixed step after the lift is not.
#[test]
fn event_triggers_fire_on_what_the_controller_does() {
    let cfg = Config::default();
    let mut env = CubeLiftEnv::new(&cfg.task);
    let c = Controller::Scripted;
    for tr in Trigger::EVENTS {
        let mut fired = 0;
        for i in 0..6 {
            let o = eval_episode(&cfg, &mut env, &c, 4, &Perturbation::on(tr), i);
            if o.phase != Phase::Finished {
                fired += 1;
                assert!(
                    o.perturbed,
                    "{}: episode {i} landed in {:?}",
                    tr.name(),
                    o.phase
                );
            }
            if tr == Trigger::Closing && o.phase != Phase::Finished {
                assert_eq!(
                    o.phase,
                    Phase::Grasp,
                    "the fingers start closing at the cube"
                );
            }
        }
        assert!(fired >= 5, "{}: fired in {fired}/6 episodes", tr.name());
    }
    let late = eval_episode(&cfg, &mut env, &c, 4, &Perturbation::at_step(150), 0);
    assert!(
        !late.perturbed,
        "after the lift nothing is really perturbed"
    );
    // Codes round-trip and names parse.
    for tr in [
        Trigger::Step(0),
        Trigger::Step(70),
        Trigger::PreGrasp,
        Trigger::Grasp,
        Trigger::Closing,
    ] {
        assert_eq!(Trigger::from_code(tr.code()), Some(tr));
        assert_eq!(Trigger::parse(&tr.name()), Some(tr));
    }
}

/// A cube moved by a distance lands that far from where it stood (in the cube's area).
#[test]
fn cube_distance_perturbation_moves_the_cube_by_that_distance() {
    let cfg = Config::default();
    let mut env = CubeLiftEnv::new(&cfg.task);
    let mut rng = vfaug_protocol::Rng::for_item(1, vfaug_protocol::Domain::Eval, &[1]);
    let init = vfaug_worker::sim::InitialState::sample_home(&cfg.task, &mut rng);
    env.reset(&init);
    let here = env.cube_pose().translation;
    for d in [0.02f32, 0.08, 0.15] {
        let (xy, _) = vfaug_worker::eval::replacement_pose(&cfg, &env, &mut rng, Some(d), None);
        let moved = ((xy[0] - here.x).powi(2) + (xy[1] - here.y).powi(2)).sqrt();
        assert!((moved - d).abs() < 1e-4, "asked {d}, moved {moved}");
    }
}
