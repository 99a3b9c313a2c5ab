//! Regression tests of the velocity field, one per failure geometry the re-approaching field was
//! built for: in each, the cube (or the gripper) is moved at a bad moment, in real physics, and
//! the field must still lift the cube within the task's horizon.
//!
//! Before it, the field's phase could only move forward and its anchor froze at the closing: after
//! a late move it swept the open jaws sideways at grasp height into the cube, and after a move
//! during or after the closing it went back to the bottom of the descent beside the new cube.

use vfaug_protocol::{Config, Domain, Rng};
use vfaug_worker::demos::{GraspLaw, generate_demo_from};
use vfaug_worker::field::VelocityField;
use vfaug_worker::rollout::clear_of;
use vfaug_worker::scripted::grasp_height;
use vfaug_worker::sim::{CubeLiftEnv, InitialState};

/// Where the cube goes: offset (along the gripper's jaw axis, across it) from where it stands
/// and a yaw change; the first of `offsets` that is clear of the gripper is taken.
struct Move {
    offsets: &'static [(f32, f32, f32)],
}

/// What a run saw.
#[derive(Debug)]
struct Outcome {
    success: bool,
    moved_at: Option<u32>,
    steps: u32,
}

/// Runs the field from home with the cube of `seed`, applies `mv` at the first step `when`
/// holds, and runs on until success or the horizon.
fn run(
    cfg: &Config,
    env: &mut CubeLiftEnv,
    seed: u64,
    when: impl Fn(&CubeLiftEnv, u32) -> bool,
    mv: &Move,
    push_ee: Option<[f32; 3]>,
) -> Outcome {
    let mut rng = Rng::for_item(seed, Domain::Eval, &[77, seed]);
    let init = InitialState::sample_home(&cfg.task, &mut rng);
    let demo = generate_demo_from(cfg, env, &init).expect("the demonstration succeeds");
    let field = VelocityField::new(&demo, cfg);
    let mut obs = env.reset(&init);
    let mut moved_at = None;
    for step in 0..cfg.task.horizon {
        if moved_at.is_none() && when(env, step) {
            let c = env.cube_pose().translation;
            let yaw = env.ee_yaw();
            let (s, co) = (yaw.sin(), yaw.cos());
            if let Some(p) = push_ee {
                env.teleport_ee(p, yaw);
            }
            let e = env.ee_pos();
            for &(along, across, dyaw) in mv.offsets {
                let xy = [c.x + co * along - s * across, c.y + s * along + co * across];
                let cyaw = env.cube_yaw() + dyaw;
                if clear_of(cfg, e.to_array(), yaw, [xy[0], xy[1], c.z], cyaw) {
                    env.teleport_cube(xy, cyaw);
                    moved_at = Some(step);
                    break;
                }
            }
            assert!(moved_at.is_some(), "seed {seed}: no clear move");
            obs = env.observe();
        }
        let a = field.act(&obs).action;
        obs = env.step(&a);
        if env.success() {
            return Outcome {
                success: true,
                moved_at,
                steps: step + 1,
            };
        }
    }
    Outcome {
        success: false,
        moved_at,
        steps: cfg.task.horizon,
    }
}

fn check(name: &str, outcomes: &[Outcome]) {
    for (i, o) in outcomes.iter().enumerate() {
        let moved = o
            .moved_at
            .unwrap_or_else(|| panic!("{name} #{i}: the move never happened"));
        assert!(
            o.success,
            "{name} #{i}: the field did not lift the cube: {o:?}"
        );
        assert!(
            o.steps > moved,
            "{name} #{i}: lifted before the move: {o:?}"
        );
    }
}

const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

/// Runs every seed with the move `mv` at the first step `when` holds; each must recover.
fn all_recover(name: &str, cfg: &Config, when: impl Fn(&CubeLiftEnv, u32) -> bool, mv: &Move) {
    let mut env = CubeLiftEnv::new(&cfg.task);
    let out: Vec<_> = SEEDS
        .iter()
        .map(|&s| run(cfg, &mut env, s, &when, mv, None))
        .collect();
    check(name, &out);
}

#[test]
fn cube_moved_under_the_descending_gripper() {
    let cfg = Config::default();
    let low = grasp_height(&cfg.task) + 0.045;
    // The cube shifted along the jaw axis so that a finger hangs right above it, turned by 30°.
    let mv = Move {
        offsets: &[(0.045, 0.0, 0.5), (0.05, 0.0, 0.5), (0.055, 0.01, 0.5)],
    };
    all_recover(
        "under the descending gripper",
        &cfg,
        |e, t| t > 40 && e.ee_pos().z < low,
        &mv,
    );
}

#[test]
fn cube_moved_beside_the_jaws_at_grasp_height() {
    let cfg = Config::default();
    let near = grasp_height(&cfg.task) + 0.003;
    // Across the jaws (the open fingers would sweep into it), still on the table.
    let mv = Move {
        offsets: &[(0.0, 0.05, 0.2), (0.0, 0.055, 0.2), (0.0, 0.06, 0.2)],
    };
    all_recover(
        "beside the jaws at grasp height",
        &cfg,
        |e, t| t > 40 && e.ee_pos().z < near,
        &mv,
    );
}

#[test]
fn cube_moved_while_the_fingers_close() {
    let cfg = Config::default();
    let max = cfg.task.gripper.max_opening;
    let mv = Move {
        offsets: &[(0.0, 0.06, -0.4), (0.0, -0.07, 0.4), (0.08, 0.08, 0.0)],
    };
    all_recover(
        "while the fingers close",
        &cfg,
        |e, _| e.opening() < max - 0.003 && e.cube_lift() < 0.002,
        &mv,
    );
}

#[test]
fn cube_moved_beside_the_jaws_after_closing() {
    let cfg = Config::default();
    let law = GraspLaw::new(&cfg);
    // The fingers hold the cube, the lift has not started: the cube is pulled out and put down
    // beside the closed jaws.
    let mv = Move {
        offsets: &[(0.0, 0.055, 0.3), (0.0, -0.06, 0.3), (0.0, 0.07, 0.0)],
    };
    all_recover(
        "beside the jaws after closing",
        &cfg,
        |e, _| law.held(&e.observe()) && e.cube_lift() < 0.001,
        &mv,
    );
}

#[test]
fn gripper_pushed_low_beside_the_cube() {
    let cfg = Config::default();
    let mut env = CubeLiftEnv::new(&cfg.task);
    let z = grasp_height(&cfg.task);
    let out: Vec<_> = SEEDS
        .iter()
        .map(|&s| {
            // At step 30 the gripper is put at grasp height 9 cm beside the jaws from the cube
            // (the cube stays where it is: the empty move below is the identity).
            let pushed = {
                let mut rng = Rng::for_item(s, Domain::Eval, &[77, s]);
                let init = InitialState::sample_home(&cfg.task, &mut rng);
                [init.cube_xy[0], init.cube_xy[1] + 0.09, z]
            };
            run(
                &cfg,
                &mut env,
                s,
                |_, t| t == 30,
                &Move {
                    offsets: &[(0.0, 0.0, 0.0)],
                },
                Some(pushed),
            )
        })
        .collect();
    for (i, o) in out.iter().enumerate() {
        assert!(o.success, "pushed #{i}: {o:?}");
    }
}
