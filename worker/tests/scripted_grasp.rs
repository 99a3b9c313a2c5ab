//! The scripted grasp lifts the cube from randomized poses, without slip or interpenetration.

use vfaug_protocol::{Domain, Rng, TaskConfig};
use vfaug_worker::{CubeLiftEnv, InitialState, ScriptedParams, run_scripted};

#[test]
fn scripted_grasp_quality_on_randomized_cubes() {
    let cfg = TaskConfig::default();
    let mut env = CubeLiftEnv::new(&cfg);
    let n = 40;
    let mut ok = 0;
    let (mut slip, mut pen) = (0.0f32, 0.0f32);
    for i in 0..n {
        let mut rng = Rng::for_item(7, Domain::Sim, &[i]);
        let init = InitialState::sample_home(&cfg, &mut rng);
        env.reset(&init);
        let s = run_scripted(&mut env, ScriptedParams::default());
        eprintln!("{i}: {s:?} lift {:.3}", env.cube_lift());
        ok += s.success as u32;
        slip = slip.max(s.max_slip);
        pen = pen.max(s.max_penetration);
    }
    eprintln!(
        "ok {ok}/{n} slip {:.2} mm pen {:.2} mm",
        slip * 1e3,
        pen * 1e3
    );
    assert_eq!(ok, n as u32, "every scripted grasp must succeed");
    assert!(slip < 0.002, "slip {slip}");
    assert!(pen < 0.002, "penetration {pen}");
}

/// Friction is physical: below the Coulomb limit (2μF < mg) the fingers cannot hold the cube.
#[test]
fn grasp_with_too_little_friction_drops_the_cube() {
    let mut cfg = TaskConfig::default();
    // Averaged pad/cube friction 0.02 with 10 N a finger holds 0.4 N < 0.98 N of weight.
    cfg.cube.friction = 0.02;
    cfg.gripper.friction = 0.02;
    let mut env = CubeLiftEnv::new(&cfg);
    let mut rng = Rng::for_item(7, Domain::Sim, &[0]);
    env.reset(&InitialState::sample_home(&cfg, &mut rng));
    let s = run_scripted(&mut env, ScriptedParams::default());
    assert!(
        !s.success,
        "a cube held below the Coulomb limit must slip out: {s:?}"
    );
}

/// The generation jobs' environments skip the interpenetration query: the physics, and so every
/// observation, must be the very same bits as with it; only the reported penetration is 0.
#[test]
fn without_the_penetration_query_the_physics_is_the_same() {
    let cfg = TaskConfig::default();
    let mut with = CubeLiftEnv::new(&cfg);
    let mut without = CubeLiftEnv::new(&cfg).without_penetration_query();
    let init = InitialState::sample_home(&cfg, &mut Rng::for_item(7, Domain::Sim, &[3]));
    with.reset(&init);
    without.reset(&init);
    let a = run_scripted(&mut with, ScriptedParams::default());
    let b = run_scripted(&mut without, ScriptedParams::default());
    assert!(a.success && b.success);
    assert_eq!(with.state_hash(), without.state_hash());
    assert_eq!(with.observe().to_array(), without.observe().to_array());
    assert!(
        with.max_penetration() > 0.0,
        "the grasp presses the pads in a little"
    );
    assert_eq!(without.max_penetration(), 0.0);
}
