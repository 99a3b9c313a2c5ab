//! Small deterministic math helpers.
//!
//! Transcendentals go through `libm` rather than `f32::sin` & co., whose results may differ by
//! platform; together with rapier's `enhanced-determinism` this keeps runs bit-identical across
//! machines (DESIGN.md).

use rapier3d::math::{Rotation, Vector};

/// Rotation about +z by `yaw` radians.
pub fn quat_yaw(yaw: f32) -> Rotation {
    let h = 0.5 * yaw;
    Rotation::from_xyzw(0.0, 0.0, libm::sinf(h), libm::cosf(h))
}

/// Yaw (rotation about +z) of a rotation, by projecting its x axis on the table plane.
pub fn yaw_of(q: Rotation) -> f32 {
    let x = q * Vector::X;
    libm::atan2f(x.y, x.x)
}

/// Yaw of a cube's orientation, modulo the cube's quarter-turn symmetry: the heading of its body
/// x axis, or of its y axis when the x axis points up or down (a cube knocked onto another face;
/// the x axis' heading is then meaningless). Flat cubes keep the x axis, bit for bit.
pub fn cube_yaw_of(q: [f32; 4]) -> f32 {
    let [x, y, z, w] = q;
    // Body x and y axes in the world (columns of the rotation matrix).
    let ax = [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y + w * z),
        2.0 * (x * z - w * y),
    ];
    let ay = [
        2.0 * (x * y - w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z + w * x),
    ];
    let a = if ax[2].abs() > 0.5 && ay[2].abs() < ax[2].abs() {
        ay
    } else {
        ax
    };
    libm::atan2f(a[1], a[0])
}

/// `a` wrapped into (−π, π].
pub fn wrap_pi(a: f32) -> f32 {
    let two_pi = 2.0 * core::f32::consts::PI;
    let mut r = libm::fmodf(a + core::f32::consts::PI, two_pi);
    if r < 0.0 {
        r += two_pi;
    }
    r - core::f32::consts::PI
}

/// The yaw among `yaw + k·π/2` closest to `reference`: a cube looks the same every quarter turn,
/// so the gripper can take whichever face pair needs the least rotation.
pub fn closest_quarter_turn(yaw: f32, reference: f32) -> f32 {
    let q = core::f32::consts::FRAC_PI_2;
    let k = libm::roundf((reference - yaw) / q);
    yaw + k * q
}

/// cos and sin.
pub fn cos_sin(a: f32) -> [f32; 2] {
    [libm::cosf(a), libm::sinf(a)]
}

/// Scales `v` down so its length is at most `max`.
pub fn clamp_norm(v: Vector, max: f32) -> Vector {
    let n = v.length();
    if n > max && n > 0.0 { v * (max / n) } else { v }
}

/// FNV-1a over 32-bit words: a cheap, stable hash of simulation state.
#[derive(Debug, Clone)]
pub struct Fnv(pub u64);

impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    /// Mixes the bytes of `x`.
    pub fn u32(&mut self, x: u32) {
        for b in x.to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x100_0000_01b3);
        }
    }
    /// Mixes the exact bits of `x`.
    pub fn f32(&mut self, x: f32) {
        self.u32(x.to_bits());
    }
    /// Mixes the exact bits of each component.
    pub fn vec(&mut self, v: Vector) {
        self.f32(v.x);
        self.f32(v.y);
        self.f32(v.z);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_round_trip_and_wrap() {
        for &a in &[-3.0f32, -1.0, 0.0, 0.5, 3.1] {
            assert!((yaw_of(quat_yaw(a)) - a).abs() < 1e-5, "{a}");
        }
        assert!((wrap_pi(2.5 * core::f32::consts::PI) - 0.5 * core::f32::consts::PI).abs() < 1e-5);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-6);
        let q = closest_quarter_turn(1.4, 0.0);
        assert!((q - (1.4 - core::f32::consts::FRAC_PI_2)).abs() < 1e-6);
    }
}
