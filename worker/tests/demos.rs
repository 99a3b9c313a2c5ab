//! Planned demonstrations executed in physics: they lift the cube, meet their keyframes, keep
//! their clearance, and are reproducible.

use vfaug_protocol::{BoxObstacle, Config};
use vfaug_worker::CubeLiftEnv;
use vfaug_worker::demos::{demo_initial_state, generate_demo, plan_grasp};
use vfaug_worker::planner::PlanError;

fn run(cfg: &Config, random_start: bool, n: u64) -> (u64, Vec<f64>) {
    let mut env = CubeLiftEnv::new(&cfg.task);
    let mut ok = 0;
    let mut ms = Vec::new();
    for id in 0..n {
        let out = generate_demo(cfg, &mut env, 5, id, random_start);
        ms.push(out.plan_ms);
        match &out.result {
            Ok(d) if d.success => ok += 1,
            Ok(_) => eprintln!("demo {id}: execution failed (lift {:.3})", env.cube_lift()),
            Err(e) => eprintln!("demo {id}: {e}"),
        }
    }
    ms.sort_by(f64::total_cmp);
    eprintln!(
        "random_start={random_start}: {ok}/{n}, plan ms median {:.2} max {:.2}",
        ms[ms.len() / 2],
        ms[ms.len() - 1]
    );
    (ok, ms)
}

#[test]
fn home_start_demos_lift_the_cube() {
    let (ok, _) = run(&Config::default(), false, 25);
    assert!(ok >= 25, "{ok}/25");
}

#[test]
fn random_start_demos_lift_the_cube() {
    let (ok, _) = run(&Config::default(), true, 25);
    assert!(ok >= 24, "{ok}/25");
}

#[test]
fn executed_demo_meets_its_keyframes() {
    let cfg = Config::default();
    let p = &cfg.planner;
    let mut env = CubeLiftEnv::new(&cfg.task);
    for id in 0..5 {
        let init = demo_initial_state(&cfg, 9, id, id % 2 == 1);
        let start = init.start_waypoint();
        let (sol, k) = plan_grasp(&cfg, start, init.cube_xy, init.cube_yaw).expect("plans");
        let eid = vfaug_worker::demos::demo_episode_id(id, id % 2 == 1);
        let d = vfaug_worker::demos::execute(&cfg, &mut env, &init, &sol.waypoints, eid);
        assert!(d.success);
        // obs[t] is the state at step t: ee_pos is obs[0..3], yaw from (cos, sin) at obs[3..5].
        // The pre-grasp is tracked at its step; the closing starts once the grasp pose captures
        // the gripper (within the capture tolerance, a few steps before t_grasp); the lift pose
        // is reached when the grasp law gets there: the demonstration's last state.
        let j_close = d
            .actions
            .iter()
            .position(|a| a[4] > 0.0)
            .expect("the gripper closes");
        assert!(
            j_close as u32 <= p.t_grasp,
            "demo {id}: closing starts at {j_close}"
        );
        let top = d.obs.len() - 1;
        for (t, key, tol) in [
            (p.t_pregrasp as usize, k.pregrasp, 1e-3),
            (j_close, k.grasp, cfg.field.capture_tol as f64 + 1e-4),
            (top, k.lift, 2e-3),
        ] {
            let o = d.obs[t];
            let dist = ((o[0] as f64 - key[0]).powi(2)
                + (o[1] as f64 - key[1]).powi(2)
                + (o[2] as f64 - key[2]).powi(2))
            .sqrt();
            let yaw = (o[4] as f64).atan2(o[3] as f64);
            assert!(dist < tol, "demo {id} step {t}: {dist} m off the keyframe");
            assert!(
                (yaw - key[3]).abs() < 5f64.to_radians(),
                "demo {id} step {t}: yaw {yaw} vs {}",
                key[3]
            );
        }
        // No clock: the grip command is −1 before the closing and +1 from it on, and the lift
        // starts within 10 steps of the closing.
        assert!(d.actions[..j_close].iter().all(|a| a[4] == -1.0));
        assert!(d.actions[j_close..].iter().all(|a| a[4] == 1.0));
        let lift = (j_close..d.actions.len())
            .find(|&j| d.actions[j][2] > 1e-4)
            .expect("lifts");
        assert!(
            lift - j_close <= 10,
            "demo {id}: lift {lift}, closing {j_close}"
        );
        assert!(
            sol.min_clearance >= p.margin as f64 - 1e-9,
            "{}",
            sol.min_clearance
        );
    }
}

#[test]
fn obstacle_over_the_cube_makes_the_request_infeasible() {
    let mut cfg = Config::default();
    let init = demo_initial_state(&cfg, 1, 0, false);
    cfg.task.obstacles.push(BoxObstacle {
        center: [init.cube_xy[0], init.cube_xy[1], 0.12],
        half_extents: [0.05, 0.05, 0.02],
    });
    let start = [0.0, 0.0, 0.25, 0.0];
    match plan_grasp(&cfg, start, init.cube_xy, init.cube_yaw) {
        Err(PlanError::InCollision { obstacle, .. }) => {
            assert_eq!(obstacle, "task.obstacles[0]")
        }
        other => panic!("expected InCollision, got {other:?}"),
    }
}

#[test]
fn demo_plans_are_deterministic() {
    let cfg = Config::default();
    let mut env = CubeLiftEnv::new(&cfg.task);
    let a = generate_demo(&cfg, &mut env, 3, 7, true)
        .result
        .expect("plans");
    let b = generate_demo(&cfg, &mut env, 3, 7, true)
        .result
        .expect("plans");
    assert_eq!(a, b);
}
