//! Observation and action layouts, defined once for every crate and file format.
//!
//! Layout v2 appended `gripper_target` (the finger motors' commanded opening) to the observation:
//! with it a policy can tell the steps of a closing gripper apart (v1 files are refused by name).
//!
//! The flat `[f32; N]` forms are what datasets and policies see; the named structs are what code
//! reads. `FIELDS` lists the named slices in order so exports and plots can label columns.

/// Version of the observation/action layout. Bump on any change to the field lists below.
pub const LAYOUT_VERSION: u32 = 2;

/// Number of floats in a flat observation.
pub const OBS_DIM: usize = 17;
/// Number of floats in a flat action.
pub const ACTION_DIM: usize = 5;

/// A named slice of a flat vector: `(name, offset, length)`.
pub type Field = (&'static str, usize, usize);

/// Low-dimensional observation of the cube-lifting task (world frame, metres, radians).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observation {
    /// End-effector (grasp centre between the fingertips) position.
    pub ee_pos: [f32; 3],
    /// cos and sin of the end-effector yaw (continuous, unlike the angle).
    pub ee_yaw_cos_sin: [f32; 2],
    /// Distance between the inner faces of the fingers.
    pub gripper_opening: f32,
    /// Cube centre position.
    pub cube_pos: [f32; 3],
    /// Cube orientation as a unit quaternion `[x, y, z, w]`, modulo the cube's symmetries: a
    /// cube rolled onto another face reads as the upright cube it looks like (yaw in
    /// [−45°, 45°]); an upright cube's is its physics quaternion.
    pub cube_quat: [f32; 4],
    /// Cube position minus end-effector position.
    pub cube_rel_ee: [f32; 3],
    /// The finger motors' current opening target (m): where the gripper is being driven, so the
    /// steps of a closing gripper differ even while the fingers already rest on the cube.
    pub gripper_target: f32,
}

impl Observation {
    /// Column names and slices of the flat form, in order.
    pub const FIELDS: [Field; 7] = [
        ("ee_pos", 0, 3),
        ("ee_yaw_cos_sin", 3, 2),
        ("gripper_opening", 5, 1),
        ("cube_pos", 6, 3),
        ("cube_quat", 9, 4),
        ("cube_rel_ee", 13, 3),
        ("gripper_target", 16, 1),
    ];

    /// The flat form, in the order of [`Self::FIELDS`].
    pub fn to_array(&self) -> [f32; OBS_DIM] {
        let mut a = [0.0; OBS_DIM];
        a[0..3].copy_from_slice(&self.ee_pos);
        a[3..5].copy_from_slice(&self.ee_yaw_cos_sin);
        a[5] = self.gripper_opening;
        a[6..9].copy_from_slice(&self.cube_pos);
        a[9..13].copy_from_slice(&self.cube_quat);
        a[13..16].copy_from_slice(&self.cube_rel_ee);
        a[16] = self.gripper_target;
        a
    }

    /// Inverse of [`Self::to_array`].
    pub fn from_array(a: &[f32; OBS_DIM]) -> Self {
        let s3 = |o: usize| [a[o], a[o + 1], a[o + 2]];
        Self {
            ee_pos: s3(0),
            ee_yaw_cos_sin: [a[3], a[4]],
            gripper_opening: a[5],
            cube_pos: s3(6),
            cube_quat: [a[9], a[10], a[11], a[12]],
            cube_rel_ee: s3(13),
            gripper_target: a[16],
        }
    }
}

/// One control-step action: world-frame deltas and a gripper command.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Action {
    /// End-effector translation this control step (m).
    pub delta_pos: [f32; 3],
    /// End-effector yaw change this control step (rad).
    pub delta_yaw: f32,
    /// Gripper command in [-1, 1]: -1 fully open, +1 fully closed.
    pub grip: f32,
}

impl Action {
    /// Column names and slices of the flat form, in order.
    pub const FIELDS: [Field; 3] = [("delta_pos", 0, 3), ("delta_yaw", 3, 1), ("grip", 4, 1)];

    /// The flat form, in the order of [`Self::FIELDS`].
    pub fn to_array(&self) -> [f32; ACTION_DIM] {
        [
            self.delta_pos[0],
            self.delta_pos[1],
            self.delta_pos[2],
            self.delta_yaw,
            self.grip,
        ]
    }

    /// Inverse of [`Self::to_array`].
    pub fn from_array(a: &[f32; ACTION_DIM]) -> Self {
        Self {
            delta_pos: [a[0], a[1], a[2]],
            delta_yaw: a[3],
            grip: a[4],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_tile_the_flat_vectors() {
        let mut next = 0;
        for (_, off, len) in Observation::FIELDS {
            assert_eq!(off, next);
            next += len;
        }
        assert_eq!(next, OBS_DIM);
        next = 0;
        for (_, off, len) in Action::FIELDS {
            assert_eq!(off, next);
            next += len;
        }
        assert_eq!(next, ACTION_DIM);
    }

    #[test]
    fn flat_round_trip() {
        let mut a = [0.0f32; OBS_DIM];
        for (i, v) in a.iter_mut().enumerate() {
            *v = i as f32 * 0.5 - 3.0;
        }
        assert_eq!(Observation::from_array(&a).to_array(), a);
        let b = [0.1, -0.2, 0.3, -0.4, 0.5];
        assert_eq!(Action::from_array(&b).to_array(), b);
    }
}
