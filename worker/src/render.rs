//! Camera observations: RGB and depth images of the scene, rendered on the CPU by casting one
//! ray per pixel against the scene's boxes ([`crate::scene`]).
//!
//! Why a ray caster of our own and not a rasterizer or a GPU renderer: the scene is six boxes,
//! so an exact ray–box (slab) test per pixel is a few hundred nanoseconds, needs no GPU, window
//! system or C library, and is deterministic to the bit (plain f32 arithmetic in a fixed order,
//! no threads) — the images of a dataset are as reproducible as its states. Shading is Lambert
//! with one directional light, a shadow ray, an ambient term and a checkered table so motion is
//! visible; depth is the distance along the optical axis (m), 0 where a ray hits nothing.
//!
//! Two cameras (ROS optical frames: x right, y down, z forward): a fixed scene camera looking at
//! the cube's area from the front right, and a wrist camera on the palm looking down between the
//! fingers.

use crate::scene::{self, Part, SceneBox};
use rapier3d::math::Vector;
use vfaug_protocol::{Observation, TaskConfig};

/// Which camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraId {
    /// Fixed in the world, looking at the cube's area.
    Scene,
    /// On the palm, looking down between the fingers.
    Wrist,
}

impl CameraId {
    /// Both cameras, in recording order.
    pub const ALL: [CameraId; 2] = [CameraId::Scene, CameraId::Wrist];

    /// Short name used in topics and export keys.
    pub fn name(self) -> &'static str {
        match self {
            Self::Scene => "scene",
            Self::Wrist => "wrist",
        }
    }
}

/// Vertical field of view of the scene camera (degrees).
pub const SCENE_FOV_DEG: f32 = 45.0;
/// Scene camera position (m, world): front right, above the cube's area.
pub const SCENE_EYE: [f32; 3] = [0.40, -0.40, 0.32];
/// Point the scene camera looks at.
pub const SCENE_TARGET: [f32; 3] = [0.0, 0.0, 0.05];
/// Vertical field of view of the wrist camera (degrees).
pub const WRIST_FOV_DEG: f32 = 70.0;
/// Wrist camera position in the palm frame (m): behind the jaw plane, level with the palm.
pub const WRIST_EYE: [f32; 3] = [0.0, -0.07, 0.07];
/// Point the wrist camera looks at, in the palm frame: just below the fingertips.
pub const WRIST_TARGET: [f32; 3] = [0.0, 0.0, -0.03];

const LIGHT: [f32; 3] = [0.35, -0.55, 1.0];
const AMBIENT: f32 = 0.35;
const SKY: [f32; 3] = [0.78, 0.84, 0.92];
const CHECKER: f32 = 0.05;

/// A pinhole camera: position, optical-frame axes in the world, intrinsics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Optical centre (world).
    pub eye: Vector,
    /// Image x axis (right) in the world.
    pub right: Vector,
    /// Image y axis (down) in the world.
    pub down: Vector,
    /// Optical axis (forward) in the world.
    pub forward: Vector,
    /// Focal length in pixels (square pixels).
    pub f: f32,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
}

impl Camera {
    /// A camera at `eye` looking at `target`, with `up` roughly up in the image.
    pub fn look_at(
        eye: Vector,
        target: Vector,
        up: Vector,
        fov_y_deg: f32,
        width: u32,
        height: u32,
    ) -> Self {
        let forward = (target - eye).normalize();
        let right = forward.cross(up).normalize();
        let down = forward.cross(right);
        let f = 0.5 * height as f32 / libm::tanf(0.5 * fov_y_deg.to_radians());
        Self {
            eye,
            right,
            down,
            forward,
            f,
            width,
            height,
        }
    }

    /// Camera `id` in the state `o`.
    pub fn of(id: CameraId, o: &Observation, width: u32, height: u32) -> Self {
        match id {
            CameraId::Scene => Self::look_at(
                Vector::from(SCENE_EYE),
                Vector::from(SCENE_TARGET),
                Vector::Z,
                SCENE_FOV_DEG,
                width,
                height,
            ),
            CameraId::Wrist => {
                let ee = scene::ee_pose(o);
                Self::look_at(
                    ee.transform_point(Vector::from(WRIST_EYE)),
                    ee.transform_point(Vector::from(WRIST_TARGET)),
                    ee.rotation * Vector::Y,
                    WRIST_FOV_DEG,
                    width,
                    height,
                )
            }
        }
    }

    /// Principal point (image centre).
    pub fn center(&self) -> (f32, f32) {
        (0.5 * self.width as f32, 0.5 * self.height as f32)
    }

    /// Pixel coordinates of a world point in front of the camera.
    pub fn project(&self, p: Vector) -> Option<(f32, f32)> {
        let d = p - self.eye;
        let z = d.dot(self.forward);
        if z <= 1e-6 {
            return None;
        }
        let (cx, cy) = self.center();
        Some((
            cx + self.f * d.dot(self.right) / z,
            cy + self.f * d.dot(self.down) / z,
        ))
    }
}

/// A rendered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// RGB, 8 bits a channel, row-major from the top-left.
    pub rgb: Vec<u8>,
    /// Depth along the optical axis (m), 0 where nothing is hit; empty if depth is off.
    pub depth: Vec<f32>,
    /// Which scene part each pixel shows (`None`: sky); for tests and masks.
    pub parts: Vec<Option<Part>>,
}

/// A box prepared for ray tests: world → box rotation and back, centre, half extents, and the
/// squared radius of a sphere around it that no hit lies outside of.
struct Prepared {
    inv: rapier3d::math::Rotation,
    rot: rapier3d::math::Rotation,
    center: Vector,
    half: [f32; 3],
    bound2: f32,
}

fn prepare(boxes: &[SceneBox]) -> Vec<Prepared> {
    boxes
        .iter()
        .map(|b| {
            // 1 % and 10 µm over the half diagonal: the bound only skips boxes, so it must hold
            // for the slab test's rounding too, never the other way round.
            let r = b.half.length() * 1.01 + 1e-5;
            Prepared {
                inv: b.pose.rotation.inverse(),
                rot: b.pose.rotation,
                center: b.pose.translation,
                half: b.half.to_array(),
                bound2: r * r,
            }
        })
        .collect()
}

/// Whether the ray `o + t d` (`d` a unit vector, `oc` = the box's centre − `o`) can meet the
/// box's bounding sphere at some t > 0. A cheap test before the exact one: most rays pass far
/// from most boxes, and the exact test's rotations into the box frame cost the most.
#[inline]
fn may_hit(b: &Prepared, oc: Vector, d: Vector) -> bool {
    let tca = oc.dot(d);
    if tca < 0.0 && tca * tca > b.bound2 {
        // The whole sphere lies behind the origin.
        return false;
    }
    // The centre's offset from the ray, formed as a vector: |oc|² − tca² loses its digits to
    // cancellation for a small box far away, and would skip boxes the ray meets.
    let off = oc - d * tca;
    off.dot(off) <= b.bound2
}

/// The slab test of a ray given in the box's frame: the entry distance and the axis and sign of
/// the face entered, or `None` when the ray misses or starts inside.
#[inline]
fn slab(lo: [f32; 3], ld: [f32; 3], h: [f32; 3]) -> Option<(f32, usize, f32)> {
    let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
    let mut axis = (0usize, 0.0f32);
    for k in 0..3 {
        if ld[k].abs() < 1e-12 {
            if lo[k].abs() > h[k] {
                return None;
            }
            continue;
        }
        let inv_d = 1.0 / ld[k];
        let (mut a, mut c) = ((-h[k] - lo[k]) * inv_d, (h[k] - lo[k]) * inv_d);
        let mut sign = -1.0;
        if a > c {
            std::mem::swap(&mut a, &mut c);
            sign = 1.0;
        }
        if a > t0 {
            t0 = a;
            axis = (k, sign);
        }
        t1 = t1.min(c);
        if t0 > t1 {
            return None;
        }
    }
    // Rays start outside every box (cameras and shadow origins are offset), so t0 is the hit.
    if t0 <= 1e-5 || t0 == f32::NEG_INFINITY {
        return None;
    }
    Some((t0, axis.0, axis.1))
}

/// The nearest hit of a ray with the boxes: distance, box index, outward normal (world).
/// `local(i, b)` gives the ray's origin and direction in box `i`'s frame; the callers compute
/// whichever of the two is the same for every pixel of a frame once.
fn cast(
    boxes: &[Prepared],
    o: Vector,
    d: Vector,
    skip: Option<usize>,
    local: impl Fn(usize, &Prepared) -> (Vector, Vector),
) -> Option<(f32, usize, Vector)> {
    let mut best: Option<(f32, usize, f32, usize)> = None;
    for (i, b) in boxes.iter().enumerate() {
        if Some(i) == skip || !may_hit(b, b.center - o, d) {
            continue;
        }
        let (lo, ld) = local(i, b);
        let Some((t0, k, sign)) = slab(lo.to_array(), ld.to_array(), b.half) else {
            continue;
        };
        if best.is_none_or(|(bt, _, _, _)| t0 < bt) {
            best = Some((t0, i, sign, k));
        }
    }
    best.map(|(t, i, sign, k)| {
        let mut n = [0.0f32; 3];
        n[k] = sign;
        (t, i, boxes[i].rot * Vector::from(n))
    })
}

/// The light's direction (unit, towards the light).
fn light_dir() -> Vector {
    Vector::from(LIGHT).normalize()
}

/// Renders `boxes` through `cam`; depth too if `depth`.
pub fn render(boxes: &[SceneBox], cam: &Camera, depth: bool) -> Frame {
    let light = light_dir();
    let prepared = prepare(boxes);
    // The same for every pixel: the eye in each box's frame (primary rays) and the light's
    // direction in each box's frame (shadow rays).
    let eye_local: Vec<Vector> = prepared
        .iter()
        .map(|b| b.inv * (cam.eye - b.center))
        .collect();
    let light_local: Vec<Vector> = prepared.iter().map(|b| b.inv * light).collect();
    shade(
        boxes,
        cam,
        depth,
        |dir| {
            cast(&prepared, cam.eye, dir, None, |i, b| {
                (eye_local[i], b.inv * dir)
            })
        },
        |so, i| {
            cast(&prepared, so, light, Some(i), |j, b| {
                (b.inv * (so - b.center), light_local[j])
            })
            .is_some()
        },
    )
}

/// The pixels of a frame: `primary(dir)` is the nearest hit of the ray from the eye along `dir`
/// (distance, box, outward normal), `shadowed(p, i)` whether a ray from `p` towards the light
/// meets a box other than `i`.
fn shade(
    boxes: &[SceneBox],
    cam: &Camera,
    depth: bool,
    primary: impl Fn(Vector) -> Option<(f32, usize, Vector)>,
    shadowed: impl Fn(Vector, usize) -> bool,
) -> Frame {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut rgb = Vec::with_capacity(w * h * 3);
    let mut dep = Vec::with_capacity(if depth { w * h } else { 0 });
    let mut parts = Vec::with_capacity(w * h);
    let light = light_dir();
    let (cx, cy) = cam.center();
    for v in 0..h {
        for u in 0..w {
            let x = (u as f32 + 0.5 - cx) / cam.f;
            let y = (v as f32 + 0.5 - cy) / cam.f;
            let dir = (cam.forward + cam.right * x + cam.down * y).normalize();
            let (color, z, part) = match primary(dir) {
                None => (SKY, 0.0, None),
                Some((t, i, n)) => {
                    let b = &boxes[i];
                    let p = cam.eye + dir * t;
                    let mut c = b.part.color();
                    if b.part == Part::Table {
                        // std's `floor` (the C library's) for libm's: floor is exact either way.
                        let k = ((p.x / CHECKER).floor() + (p.y / CHECKER).floor()) as i64;
                        let s = if k.rem_euclid(2) == 0 { 1.0 } else { 0.85 };
                        c = [c[0] * s, c[1] * s, c[2] * s, c[3]];
                    }
                    let lambert = n.dot(light).max(0.0);
                    let lit = if lambert > 0.0 && shadowed(p + n * 1e-4, i) {
                        0.0
                    } else {
                        lambert
                    };
                    let s = AMBIENT + (1.0 - AMBIENT) * lit;
                    (
                        [c[0] * s, c[1] * s, c[2] * s],
                        t * dir.dot(cam.forward),
                        Some(b.part),
                    )
                }
            };
            for ch in color {
                rgb.push((ch.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
            }
            if depth {
                dep.push(z);
            }
            parts.push(part);
        }
    }
    Frame {
        width: cam.width,
        height: cam.height,
        rgb,
        depth: dep,
        parts,
    }
}

/// Renders camera `id` in the state `o` of a task configured by `cfg`.
pub fn render_camera(
    cfg: &TaskConfig,
    o: &Observation,
    id: CameraId,
    width: u32,
    height: u32,
    depth: bool,
) -> Frame {
    let boxes = scene::boxes(cfg, o);
    render(&boxes, &Camera::of(id, o, width, height), depth)
}

#[cfg(test)]
mod reference;

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(cube: [f32; 3]) -> Observation {
        Observation {
            ee_pos: [0.0, 0.0, 0.25],
            ee_yaw_cos_sin: [1.0, 0.0],
            gripper_opening: 0.09,
            cube_pos: cube,
            cube_quat: [0.0, 0.0, 0.0, 1.0],
            cube_rel_ee: [cube[0], cube[1], cube[2] - 0.25],
            gripper_target: 0.09,
        }
    }

    fn centroid(f: &Frame, part: Part) -> Option<(f32, f32, usize)> {
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
        for (i, p) in f.parts.iter().enumerate() {
            if *p == Some(part) {
                sx += (i % f.width as usize) as f32;
                sy += (i / f.width as usize) as f32;
                n += 1;
            }
        }
        (n > 0).then(|| (sx / n as f32, sy / n as f32, n))
    }

    #[test]
    fn the_cube_is_where_the_camera_projects_it_and_depth_is_its_distance() {
        let cfg = TaskConfig::default();
        let o = obs([0.05, -0.02, 0.025]);
        let cam = Camera::of(CameraId::Scene, &o, 96, 96);
        let f = render(&scene::boxes(&cfg, &o), &cam, true);
        let (cx, cy, n) = centroid(&f, Part::Cube).expect("cube visible");
        let (px, py) = cam.project(Vector::from(o.cube_pos)).expect("in front");
        assert!(
            (cx - px).abs() < 2.0 && (cy - py).abs() < 2.0,
            "{cx},{cy} vs {px},{py}"
        );
        assert!(n > 20, "cube covers {n} px");
        let i = (py as usize) * 96 + px as usize;
        let z = (Vector::from(o.cube_pos) - cam.eye).dot(cam.forward);
        // The pixel sees the cube's near surface: closer than its centre by at most half a
        // space diagonal.
        let half_diag = 0.5 * cfg.cube.size * 3f32.sqrt();
        assert!(
            f.depth[i] < z && f.depth[i] > z - half_diag,
            "depth {} vs centre {z}",
            f.depth[i]
        );
        assert_eq!(f.rgb.len(), 96 * 96 * 3);
    }

    #[test]
    fn the_wrist_camera_sees_the_fingers_and_the_cube_below() {
        let cfg = TaskConfig::default();
        let mut o = obs([0.0, 0.0, 0.025]);
        o.ee_pos = [0.0, 0.0, 0.06];
        let f = render_camera(&cfg, &o, CameraId::Wrist, 96, 96, false);
        assert!(centroid(&f, Part::Cube).is_some(), "cube under the gripper");
        assert!(
            centroid(&f, Part::FingerLeft).is_some() || centroid(&f, Part::FingerRight).is_some()
        );
        assert!(f.depth.is_empty());
    }

    /// The fast path (per-frame invariants, bounding spheres) must not change a single byte of a
    /// frame: datasets with cameras keep their sha256 across the change.
    #[test]
    fn the_fast_renderer_gives_the_reference_renderers_bytes() {
        let mut cfg = TaskConfig::default();
        cfg.obstacles.push(vfaug_protocol::config::BoxObstacle {
            center: [0.08, 0.06, 0.03],
            half_extents: [0.02, 0.015, 0.03],
        });
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut r = |lo: f32, hi: f32| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            lo + (hi - lo) * (x >> 40) as f32 / (1u64 << 24) as f32
        };
        for case in 0..40 {
            let cube = [r(-0.1, 0.1), r(-0.1, 0.1), r(0.02, 0.12)];
            let mut o = obs(cube);
            o.ee_pos = [r(-0.12, 0.12), r(-0.12, 0.12), r(0.03, 0.3)];
            let yaw = r(-3.1, 3.1);
            o.ee_yaw_cos_sin = [yaw.cos(), yaw.sin()];
            o.gripper_opening = r(0.0, 0.09);
            let (ax, ang) = (
                Vector::new(r(-1.0, 1.0), r(-1.0, 1.0), 1.0).normalize(),
                r(-3.0, 3.0),
            );
            o.cube_quat = rapier3d::math::Rotation::from_axis_angle(ax, ang).to_array();
            let boxes = scene::boxes(&cfg, &o);
            for id in CameraId::ALL {
                let cam = Camera::of(id, &o, 48, 40);
                assert_eq!(
                    render(&boxes, &cam, true),
                    reference::render(&boxes, &cam, true),
                    "case {case}, camera {}",
                    id.name()
                );
            }
        }
        // A box a few millimetres across, metres away, through a narrow camera: a box that looks
        // tiny is where the bounding test's rounding could skip a ray that meets it.
        let mut far = TaskConfig::default();
        far.obstacles.push(vfaug_protocol::config::BoxObstacle {
            center: [3.0, 3.0, 1.0],
            half_extents: [0.002, 0.0015, 0.0025],
        });
        let o = obs([0.0, 0.0, 0.025]);
        let boxes = scene::boxes(&far, &o);
        let (eye, target) = (Vector::from(SCENE_EYE), Vector::new(3.0, 3.0, 1.0));
        for fov in [0.1, 0.5] {
            let cam = Camera::look_at(eye, target, Vector::Z, fov, 64, 64);
            let f = render(&boxes, &cam, true);
            assert!(
                f.parts.contains(&Some(Part::Obstacle)),
                "fov {fov}: the box is seen"
            );
            assert_eq!(f, reference::render(&boxes, &cam, true), "fov {fov}");
        }
    }

    #[test]
    fn rendering_is_deterministic() {
        let cfg = TaskConfig::default();
        let o = obs([0.03, 0.04, 0.025]);
        let a = render_camera(&cfg, &o, CameraId::Scene, 64, 48, true);
        let b = render_camera(&cfg, &o, CameraId::Scene, 64, 48, true);
        assert_eq!(a, b);
    }
}
