//! The task's scene as boxes, reconstructed from a recorded observation.
//!
//! Every body of the scene is a box (table, cube, palm, two fingers, configured obstacles), and
//! an observation with the configuration pins down where each one is: the palm is kinematic at
//! the end-effector pose (position + yaw), the fingers sit on the palm's jaw axis at the measured
//! opening, the cube pose is observed. The Foxglove scene of the MCAP dataset and the camera
//! renderer both draw from this one description, so neither repeats the geometry of
//! [`crate::sim`].

use crate::math::quat_yaw;
use crate::sim::{FingerGeom, TABLE_CENTER, TABLE_HALF};
use rapier3d::math::{Pose, Rotation, Vector};
use vfaug_protocol::{Observation, TaskConfig};

/// Which body a box is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The table (top face at z = 0).
    Table,
    /// The cube.
    Cube,
    /// The gripper's palm.
    Palm,
    /// The finger on the palm's −x side.
    FingerLeft,
    /// The finger on the palm's +x side.
    FingerRight,
    /// A configured box obstacle.
    Obstacle,
}

impl Part {
    /// Entity id in the Foxglove scene.
    pub fn name(self) -> &'static str {
        match self {
            Self::Table => "table",
            Self::Cube => "cube",
            Self::Palm => "palm",
            Self::FingerLeft => "finger_left",
            Self::FingerRight => "finger_right",
            Self::Obstacle => "obstacle",
        }
    }

    /// Display colour, linear RGBA in [0, 1].
    pub fn color(self) -> [f32; 4] {
        match self {
            Self::Table => [0.55, 0.45, 0.35, 1.0],
            Self::Cube => [0.85, 0.15, 0.12, 1.0],
            Self::Palm => [0.25, 0.28, 0.32, 1.0],
            Self::FingerLeft | Self::FingerRight => [0.55, 0.58, 0.62, 1.0],
            Self::Obstacle => [0.2, 0.45, 0.75, 1.0],
        }
    }
}

/// An oriented box of the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneBox {
    /// Which body.
    pub part: Part,
    /// Centre and orientation in the world.
    pub pose: Pose,
    /// Half extents along the box's own axes (m).
    pub half: Vector,
}

/// End-effector yaw from the observation's (cos, sin).
pub fn ee_yaw(o: &Observation) -> f32 {
    libm::atan2f(o.ee_yaw_cos_sin[1], o.ee_yaw_cos_sin[0])
}

/// The palm frame (end-effector point, yaw) of an observation.
pub fn ee_pose(o: &Observation) -> Pose {
    Pose::from_parts(Vector::from(o.ee_pos), quat_yaw(ee_yaw(o)))
}

/// The boxes of the scene in the state `o`: table, cube, palm, fingers, obstacles.
pub fn boxes(cfg: &TaskConfig, o: &Observation) -> Vec<SceneBox> {
    let g = FingerGeom::of(cfg);
    let ee = ee_pose(o);
    let q = o.cube_quat;
    let cube_rot = Rotation::from_xyzw(q[0], q[1], q[2], q[3]).normalize();
    // Room for the fingers and the obstacles too: growing it was an allocation a step.
    let mut v = Vec::with_capacity(5 + cfg.obstacles.len());
    v.extend([
        SceneBox {
            part: Part::Table,
            pose: Pose::from_parts(Vector::from(TABLE_CENTER), Rotation::IDENTITY),
            half: Vector::from(TABLE_HALF),
        },
        SceneBox {
            part: Part::Cube,
            pose: Pose::from_parts(Vector::from(o.cube_pos), cube_rot),
            half: Vector::splat(0.5 * cfg.cube.size),
        },
        SceneBox {
            part: Part::Palm,
            pose: Pose::from_parts(
                ee.transform_point(Vector::new(0.0, 0.0, g.palm_z)),
                ee.rotation,
            ),
            half: Vector::from(cfg.gripper.palm_size) * 0.5,
        },
    ]);
    let coord = g.coord(o.gripper_opening);
    for (part, side) in [(Part::FingerLeft, -1.0f32), (Part::FingerRight, 1.0)] {
        v.push(SceneBox {
            part,
            pose: Pose::from_parts(
                ee.transform_point(Vector::new(side * coord, 0.0, g.center_z)),
                ee.rotation,
            ),
            half: g.half,
        });
    }
    for ob in &cfg.obstacles {
        v.push(SceneBox {
            part: Part::Obstacle,
            pose: Pose::from_parts(Vector::from(ob.center), Rotation::IDENTITY),
            half: Vector::from(ob.half_extents),
        });
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{CubeLiftEnv, InitialState};
    use crate::{ScriptedGrasp, ScriptedParams};
    use vfaug_protocol::{Domain, Rng};

    /// The boxes rebuilt from observations sit where the physics bodies are, through a whole
    /// scripted grasp and lift (the fingers are dynamic, so they may lag the palm a little).
    #[test]
    fn boxes_from_observations_match_the_physics_bodies() {
        let cfg = TaskConfig::default();
        let mut env = CubeLiftEnv::new(&cfg);
        let init = InitialState::sample_home(&cfg, &mut Rng::for_item(3, Domain::Sim, &[0]));
        let mut o = env.reset(&init);
        let mut ctrl = ScriptedGrasp::new(ScriptedParams::default());
        let mut worst = 0.0f32;
        while env.step_count() < cfg.horizon {
            let b = boxes(&cfg, &o);
            assert_eq!(b[1].pose.translation, env.cube_pose().translation);
            let palm = env.palm_pose();
            assert!((b[2].pose.rotation.dot(palm.rotation)).abs() > 0.9999);
            for (i, f) in env.finger_poses().iter().enumerate() {
                worst = worst.max((b[3 + i].pose.translation - f.translation).length());
            }
            let a = ctrl.act(&env);
            o = env.step(&a);
        }
        assert!(env.success(), "the scripted grasp lifts the cube");
        assert!(worst < 2e-3, "finger boxes off by {worst} m");
    }
}
