//! Small deterministic math helpers.
//!
//! Transcendentals go through `libm` rather than `f32::sin` & co., whose results may differ by
//! platform; together with rapier's `enhanced-determinism` this keeps runs bit-identical across
//! machines (the golden state hash in `tests/tests/cli.rs`; ARCHITECTURE.md, Invariants).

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

/// A cube's orientation modulo the cube's symmetries, as the observation reports it: a cube
/// resting on its own bottom face (its body z axis the most vertical of its axes, pointing up)
/// keeps its quaternion bit for bit; a cube rolled onto another face is reported as the
/// upright cube it looks like — the body axis that points up taken as z, then turned a quarter
/// turn at a time about it to a yaw in [−45°, 45°] (w ≥ 0).
///
/// Why: the six faces are alike, so a rolled cube is the same object in the same place as an
/// upright one, and a policy (or a pose estimator) cannot tell them apart. Reported raw, a cube
/// knocked over by the gripper has a quaternion no demonstration or recovery ever shows
/// (docs/policies.md: most of the Diffusion Policy's pre-grasp failures). Demonstrations and
/// field rollouts keep the cube upright, so their datasets do not change (the default dataset is
/// byte-identical); on-policy episodes, where a learner drives and may knock the cube over, can.
pub fn canonical_cube_quat(q: [f32; 4]) -> [f32; 4] {
    let r = Rotation::from_xyzw(q[0], q[1], q[2], q[3]);
    let up = [(r * Vector::X).z, (r * Vector::Y).z, (r * Vector::Z).z];
    let mut i = 2;
    for k in [0, 1] {
        if up[k].abs() > up[i].abs() {
            i = k;
        }
    }
    let pos = up[i] > 0.0;
    if i == 2 && pos {
        return q;
    }
    let h = core::f32::consts::FRAC_1_SQRT_2;
    // The body rotation taking +z onto the body axis that points up.
    let s = match (i, pos) {
        (0, true) => Rotation::from_xyzw(0.0, h, 0.0, h),
        (0, false) => Rotation::from_xyzw(0.0, -h, 0.0, h),
        (1, true) => Rotation::from_xyzw(-h, 0.0, 0.0, h),
        (1, false) => Rotation::from_xyzw(h, 0.0, 0.0, h),
        _ => Rotation::from_xyzw(1.0, 0.0, 0.0, 0.0),
    };
    let c = r * s;
    let quarter = core::f32::consts::FRAC_PI_2;
    let k = libm::roundf(yaw_of(c) / quarter);
    let c = (c * quat_yaw(-k * quarter)).normalize();
    let c = if c.w < 0.0 { -c } else { c };
    [c.x, c.y, c.z, c.w]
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

/// Euclidean length of a 3-vector (`sqrt` is exactly rounded, so deterministic).
pub fn norm3(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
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

    /// The 24 rotations that map a cube onto itself: quarter turns about x, y and z composed.
    fn cube_symmetries() -> Vec<Rotation> {
        let h = core::f32::consts::FRAC_1_SQRT_2;
        let gens = [
            Rotation::from_xyzw(h, 0.0, 0.0, h),
            Rotation::from_xyzw(0.0, h, 0.0, h),
            Rotation::from_xyzw(0.0, 0.0, h, h),
        ];
        let mut all = vec![Rotation::IDENTITY];
        let mut i = 0;
        while i < all.len() {
            for g in gens {
                let n = (all[i] * g).normalize();
                if all.iter().all(|a| a.dot(n).abs() < 0.999) {
                    all.push(n);
                }
            }
            i += 1;
        }
        all
    }

    fn xyzw(r: Rotation) -> [f32; 4] {
        [r.x, r.y, r.z, r.w]
    }

    #[test]
    fn an_upright_cube_keeps_its_quaternion_bit_for_bit() {
        for yaw_deg in [-45.0f32, -30.0, -0.5, 0.0, 12.0, 44.9, 45.0] {
            for tilt in [0.0f32, 0.05, -0.3] {
                let q = quat_yaw(yaw_deg.to_radians())
                    * Rotation::from_xyzw(libm::sinf(0.5 * tilt), 0.0, 0.0, libm::cosf(0.5 * tilt));
                let q = xyzw(q);
                assert_eq!(canonical_cube_quat(q), q, "yaw {yaw_deg}, tilt {tilt}");
                let neg = q.map(|v| -v);
                assert_eq!(canonical_cube_quat(neg), neg);
            }
        }
    }

    #[test]
    fn a_rolled_cube_reads_as_the_upright_cube_it_looks_like() {
        let syms = cube_symmetries();
        assert_eq!(syms.len(), 24);
        for yaw_deg in [-44.0f32, -20.0, 0.0, 7.5, 44.0] {
            let upright = quat_yaw(yaw_deg.to_radians());
            for s in &syms {
                let q = xyzw(upright * *s);
                let c = canonical_cube_quat(q);
                if (*s * Vector::Z).z > 0.9 {
                    // Still on its bottom face (a quarter turn about z): untouched.
                    assert_eq!(c, q);
                    continue;
                }
                assert!(c[3] >= 0.0, "{c:?}");
                let c = Rotation::from_xyzw(c[0], c[1], c[2], c[3]);
                assert!(
                    c.dot(upright).abs() > 1.0 - 1e-5,
                    "yaw {yaw_deg}, symmetry {s:?}: {c:?}"
                );
            }
        }
    }
}
