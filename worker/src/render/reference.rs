//! The ray tests as they were before the renderer's fast path (2026-12-21): every ray rotated into
//! every box's frame, no bounding test. With the renderer's own shading and slab test, it is what
//! `the_fast_renderer_gives_the_reference_renderers_bytes` holds the fast path's frames to.

use super::{Camera, Frame, Prepared, light_dir, prepare, shade, slab};
use crate::scene::SceneBox;
use rapier3d::math::Vector;

/// Renders `boxes` through `cam` with the plain ray test.
pub(super) fn render(boxes: &[SceneBox], cam: &Camera, depth: bool) -> Frame {
    let (light, prepared) = (light_dir(), prepare(boxes));
    shade(
        boxes,
        cam,
        depth,
        |dir| cast(&prepared, cam.eye, dir, None),
        |so, i| cast(&prepared, so, light, Some(i)).is_some(),
    )
}

/// The nearest hit of the ray `o + t d` with the boxes but `skip`: distance, box index, outward
/// normal (world).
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
        let (lo, ld) = (b.inv * (o - b.center), b.inv * d);
        let Some((t0, k, sign)) = slab(lo.to_array(), ld.to_array(), b.half) else {
            continue;
        };
        if best.is_none_or(|(bt, _, _)| t0 < bt) {
            let mut n = [0.0f32; 3];
            n[k] = sign;
            best = Some((t0, i, b.rot * Vector::from(n)));
        }
    }
    best
}
