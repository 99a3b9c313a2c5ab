//! Features a policy derives from each raw observation frame and appends to it before its
//! network sees the frame.
//!
//! Why: the Diffusion Policy barely turns the gripper towards a re-placed cube. On the MLP's own
//! states after a pre-grasp re-placement (yaw error 24° median) the DP's yaw action is a tenth of
//! the MLP's (`docs/policies.md`), so it descends misaligned and lands a finger on the cube. The
//! yaw error is a nonlinear function of two fields (the end effector's (cos ψ, sin ψ) and the
//! cube's quaternion, modulo the cube's symmetry); handing it over directly, as `cube_rel_ee`
//! does for the position, leaves the network less to learn.

use crate::PolicyError;
use serde::{Deserialize, Serialize};

/// The object's yaw relative to the end effector's, as `(cos kΔψ, sin kΔψ)` with `k` the
/// object's yaw symmetry order: continuous, and zero angle wherever the gripper is aligned with
/// one of the object's faces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RelYaw {
    /// Index of the end effector's `cos ψ` (its `sin ψ` follows).
    pub ee_cos_sin: usize,
    /// Index of the object's quaternion `x` (then `y`, `z`, `w`).
    pub quat: usize,
    /// The object's yaw symmetry order (4 for a cube).
    pub order: u32,
}

impl RelYaw {
    /// Floats it appends to a frame.
    pub const DIM: usize = 2;

    /// Checks that its fields lie inside an `obs_dim`-float frame and the order is positive.
    pub fn validate(&self, obs_dim: usize) -> Result<(), PolicyError> {
        if self.ee_cos_sin + 2 > obs_dim || self.quat + 4 > obs_dim || self.order == 0 {
            return Err(PolicyError::Data(format!(
                "rel_yaw (ee_cos_sin {}, quat {}, order {}) does not fit a {obs_dim}-float \
                 observation with a positive symmetry order",
                self.ee_cos_sin, self.quat, self.order
            )));
        }
        Ok(())
    }

    /// The feature of one raw frame.
    pub fn of(&self, frame: &[f32]) -> [f32; 2] {
        let (c, s) = (
            frame[self.ee_cos_sin] as f64,
            frame[self.ee_cos_sin + 1] as f64,
        );
        let q = &frame[self.quat..self.quat + 4];
        let (x, y, z, w) = (q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64);
        let object = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        let d = self.order as f64 * (object - s.atan2(c));
        [d.cos() as f32, d.sin() as f32]
    }

    /// `rows` frames of `obs_dim` floats, each followed by its feature.
    pub fn expand(&self, obs: &[f32], obs_dim: usize) -> Vec<f32> {
        let mut out = Vec::with_capacity(obs.len() / obs_dim.max(1) * (obs_dim + Self::DIM));
        for frame in obs.chunks_exact(obs_dim) {
            out.extend_from_slice(frame);
            out.extend_from_slice(&self.of(frame));
        }
        out
    }

    /// Recomputes the feature of an expanded frame (`obs_dim` raw floats, then the feature)
    /// after its raw part changed.
    pub fn refresh(&self, frame: &mut [f32], obs_dim: usize) {
        let f = self.of(&frame[..obs_dim]);
        frame[obs_dim..obs_dim + Self::DIM].copy_from_slice(&f);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame with the end effector at yaw `ee` and an upright object at yaw `obj` (radians).
    fn frame(ee: f32, obj: f32) -> Vec<f32> {
        let h = obj / 2.0;
        vec![ee.cos(), ee.sin(), 0.0, 0.0, h.sin(), h.cos()]
    }

    const F: RelYaw = RelYaw {
        ee_cos_sin: 0,
        quat: 2,
        order: 4,
    };

    #[test]
    fn aligned_on_any_face_is_angle_zero() {
        for k in -3..=3 {
            let [c, s] = F.of(&frame(0.3, 0.3 + k as f32 * std::f32::consts::FRAC_PI_2));
            assert!(
                (c - 1.0).abs() < 1e-5 && s.abs() < 1e-5,
                "face {k}: {c} {s}"
            );
        }
    }

    #[test]
    fn the_sign_says_which_way_to_turn() {
        // The object 10° anticlockwise of the gripper: sin(4 · 10°), positive.
        let [_, s] = F.of(&frame(0.0, 10f32.to_radians()));
        assert!((s - 40f32.to_radians().sin()).abs() < 1e-5);
        let [_, s] = F.of(&frame(0.0, -10f32.to_radians()));
        assert!(s < 0.0);
    }

    #[test]
    fn expand_and_refresh_agree() {
        let mut raw = frame(0.1, 0.5);
        raw.extend(frame(-0.2, 0.9));
        let mut e = F.expand(&raw, 6);
        assert_eq!(e.len(), 16);
        assert_eq!(&e[8..14], &raw[6..12]);
        let before = e[14..16].to_vec();
        e[8..14].copy_from_slice(&frame(0.0, 0.0));
        F.refresh(&mut e[8..16], 6);
        assert_ne!(before, e[14..16].to_vec());
        assert_eq!(&e[14..16], &F.of(&frame(0.0, 0.0)));
        assert!(F.validate(6).is_ok() && F.validate(5).is_err());
    }
}
