//! Bit-identical physics: the same seed gives the same final state hash, in one process and after
//! snapshot → restore → continue versus straight through. (Across processes: tests/tests/cli.rs.)

use vfaug_protocol::{Domain, Rng, TaskConfig};
use vfaug_worker::{CubeLiftEnv, InitialState, ScriptedGrasp, ScriptedParams, run_scripted};

fn init(cfg: &TaskConfig, i: u64) -> InitialState {
    InitialState::sample_home(cfg, &mut Rng::for_item(3, Domain::Sim, &[i]))
}

#[test]
fn same_seed_same_hash_in_one_process() {
    let cfg = TaskConfig::default();
    let mut a = CubeLiftEnv::new(&cfg);
    let mut b = CubeLiftEnv::new(&cfg);
    // b runs another episode first, so leftover state would show.
    b.reset(&init(&cfg, 9));
    run_scripted(&mut b, ScriptedParams::default());
    a.reset(&init(&cfg, 1));
    b.reset(&init(&cfg, 1));
    let ha = run_scripted(&mut a, ScriptedParams::default());
    let hb = run_scripted(&mut b, ScriptedParams::default());
    assert!(ha.success);
    assert_eq!(ha.state_hash, hb.state_hash);
    a.reset(&init(&cfg, 2));
    let hc = run_scripted(&mut a, ScriptedParams::default());
    assert_ne!(
        ha.state_hash, hc.state_hash,
        "different cubes must give different states"
    );
}

/// Runs a scripted episode straight through, snapshotting at `split`; restores the snapshot
/// (through `keep`: as it is, or as bytes) into an environment that has run something else,
/// continues, and compares the final state hashes.
fn restore_continue_matches_straight_through(
    splits: &[u32],
    keep: impl Fn(vfaug_worker::Snapshot) -> vfaug_worker::Snapshot,
) {
    let cfg = TaskConfig::default();
    let params = ScriptedParams::default();
    for &split in splits {
        // Straight through, remembering the state at `split`.
        let mut env = CubeLiftEnv::new(&cfg);
        env.reset(&init(&cfg, 4));
        let mut ctrl = ScriptedGrasp::new(params);
        let mut saved = None;
        for t in 0..80 {
            if t == split {
                saved = Some((keep(env.snapshot()), ctrl.clone(), env.state_hash()));
            }
            let a = ctrl.act(&env);
            env.step(&a);
        }
        let straight = env.state_hash();
        assert!(env.success(), "episode must lift the cube by step 80");

        // Restore into an environment that has run something else, then continue.
        let (snap, mut ctrl2, hash_at_split) = saved.expect("snapshot taken");
        let mut other = CubeLiftEnv::new(&cfg);
        other.reset(&init(&cfg, 8));
        run_scripted(&mut other, params);
        other.restore(&snap);
        assert_eq!(other.state_hash(), hash_at_split);
        for _ in split..80 {
            let a = ctrl2.act(&other);
            other.step(&a);
        }
        assert_eq!(other.state_hash(), straight, "split at {split}");
    }
}

#[test]
fn snapshot_restore_continue_matches_straight_through() {
    restore_continue_matches_straight_through(&[5, 30, 45], |s| s);
}

#[test]
fn teleported_cube_rests_at_its_new_pose() {
    let cfg = TaskConfig::default();
    let mut env = CubeLiftEnv::new(&cfg);
    env.reset(&init(&cfg, 0));
    env.teleport_cube([0.07, -0.05], 0.3);
    for _ in 0..10 {
        env.step(&Default::default());
    }
    let p = env.cube_pose().translation;
    assert!(
        (p.x - 0.07).abs() < 1e-3 && (p.y + 0.05).abs() < 1e-3,
        "{p:?}"
    );
    assert!((env.cube_yaw() - 0.3).abs() < 1e-2);
    assert!(!env.success());
}

#[test]
fn actions_are_clipped_to_speed_limits_and_workspace() {
    use vfaug_protocol::Action;
    let cfg = TaskConfig::default();
    let w = &cfg.workspace;
    let mut env = CubeLiftEnv::new(&cfg);
    env.reset(&init(&cfg, 0));
    let start = env.ee_pos();
    env.step(&Action {
        delta_pos: [1.0, 0.0, 0.0],
        delta_yaw: 1.0,
        grip: -1.0,
    });
    assert!(((env.ee_pos() - start).length() - w.max_step).abs() < 1e-6);
    assert!((env.ee_yaw() - w.max_yaw_step_deg.to_radians()).abs() < 1e-6);
    for _ in 0..100 {
        env.step(&Action {
            delta_pos: [1.0, -1.0, 1.0],
            delta_yaw: f32::NAN,
            grip: f32::INFINITY,
        });
    }
    let p = env.ee_pos();
    assert!((p.x - w.max[0]).abs() < 1e-6 && (p.y - w.min[1]).abs() < 1e-6);
    assert!((p.z - w.max[2]).abs() < 1e-6);
    assert!(env.ee_yaw().is_finite());
}

/// Rollout starts cross processes as rapier's serde state (postcard bytes): restoring those
/// continues bit for bit too, also at the step before anything moved and in contact.
#[test]
fn snapshot_bytes_restore_continue_matches_straight_through() {
    restore_continue_matches_straight_through(&[0, 5, 30, 45, 60], |s| {
        let bytes = s.to_bytes();
        assert!(bytes.len() > 1000, "{} bytes", bytes.len());
        vfaug_worker::Snapshot::from_bytes(&bytes).expect("decodes")
    });
}
