//! The renderer as it was before its fast path (stop 38): each ray rotated into every box's
//! frame, no bounding test. Kept for the test that the fast path gives its bytes.

use super::{AMBIENT, CHECKER, Camera, Frame, LIGHT, SKY};
use crate::scene::{Part, SceneBox};
use rapier3d::math::Vector;

/// A box prepared for ray tests: world → box rotation and back, centre, half extents.
struct Prepared {
    inv: rapier3d::math::Rotation,
    rot: rapier3d::math::Rotation,
    center: Vector,
    half: [f32; 3],
}

fn prepare(boxes: &[SceneBox]) -> Vec<Prepared> {
    boxes
        .iter()
        .map(|b| Prepared {
            inv: b.pose.rotation.inverse(),
            rot: b.pose.rotation,
            center: b.pose.translation,
            half: b.half.to_array(),
        })
        .collect()
}

/// The nearest hit of a ray with the boxes: distance, box index, outward normal (world).
fn cast(
    boxes: &[Prepared],
    o: Vector,
    d: Vector,
    skip: Option<usize>,
) -> Option<(f32, usize, Vector)> {
    let mut best: Option<(f32, usize, Vector)> = None;
    for (i, b) in boxes.iter().enumerate() {
        if Some(i) == skip {
            continue;
        }
        let lo = b.inv * (o - b.center);
        let ld = b.inv * d;
        let (lo, ld, h) = (lo.to_array(), ld.to_array(), b.half);
        let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
        let mut axis = (0usize, 0.0f32);
        let mut hit = true;
        for k in 0..3 {
            if ld[k].abs() < 1e-12 {
                if lo[k].abs() > h[k] {
                    hit = false;
                    break;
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
                hit = false;
                break;
            }
        }
        // Rays start outside every box (cameras and shadow origins are offset), so t0 is the hit.
        if !hit || t0 <= 1e-5 || t0 == f32::NEG_INFINITY {
            continue;
        }
        if best.is_none_or(|(bt, _, _)| t0 < bt) {
            let mut n = [0.0f32; 3];
            n[axis.0] = axis.1;
            best = Some((t0, i, b.rot * Vector::from(n)));
        }
    }
    best
}

/// Renders `boxes` through `cam`; depth too if `depth`.
pub(super) fn render(boxes: &[SceneBox], cam: &Camera, depth: bool) -> Frame {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut rgb = Vec::with_capacity(w * h * 3);
    let mut dep = Vec::with_capacity(if depth { w * h } else { 0 });
    let mut parts = Vec::with_capacity(w * h);
    let light = Vector::from(LIGHT).normalize();
    let (cx, cy) = cam.center();
    let prepared = prepare(boxes);
    for v in 0..h {
        for u in 0..w {
            let x = (u as f32 + 0.5 - cx) / cam.f;
            let y = (v as f32 + 0.5 - cy) / cam.f;
            let dir = (cam.forward + cam.right * x + cam.down * y).normalize();
            let (color, z, part) = match cast(&prepared, cam.eye, dir, None) {
                None => (SKY, 0.0, None),
                Some((t, i, n)) => {
                    let b = &boxes[i];
                    let p = cam.eye + dir * t;
                    let mut c = b.part.color();
                    if b.part == Part::Table {
                        let k = (libm::floorf(p.x / CHECKER) + libm::floorf(p.y / CHECKER)) as i64;
                        let s = if k.rem_euclid(2) == 0 { 1.0 } else { 0.85 };
                        c = [c[0] * s, c[1] * s, c[2] * s, c[3]];
                    }
                    let lambert = n.dot(light).max(0.0);
                    let lit = if lambert > 0.0
                        && cast(&prepared, p + n * 1e-4, light, Some(i)).is_some()
                    {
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
