//! Foxglove messages in ros2msg/CDR: the 3D scene (`foxglove_msgs/msg/SceneUpdate`), the
//! end-effector and cube frames (`foxglove_msgs/msg/FrameTransforms`) and camera images
//! (`foxglove_msgs/msg/RawImage`).
//!
//! Each schema is the full ros2msg text with every dependency appended as a `MSG:` section, as
//! ROS 2 bags store them, so `mcap-ros2-support` decodes the messages and Foxglove renders them
//! by their schema name. Field names and order follow the `foxglove_msgs` package.

use crate::dataset::cdr::Cdr;
use vfaug_protocol::Observation;
use vfaug_worker::render::Frame;
use vfaug_worker::scene::SceneBox;

const SEP: &str =
    "================================================================================\n";

const TIME: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
const DURATION: &str = "MSG: builtin_interfaces/Duration\nint32 sec\nuint32 nanosec\n";
const POSE: &str =
    "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n";
const POINT: &str = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str =
    "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
const VECTOR3: &str = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n";
const COLOR: &str = "MSG: foxglove_msgs/Color\nfloat64 r\nfloat64 g\nfloat64 b\nfloat64 a\n";

fn join(main: &str, deps: &[&str]) -> String {
    let mut s = main.to_string();
    for d in deps {
        s.push_str(SEP);
        s.push_str(d);
    }
    s
}

/// Schema name of the scene messages.
pub const SCENE_UPDATE: &str = "foxglove_msgs/msg/SceneUpdate";
/// Schema name of the frame transforms.
pub const FRAME_TRANSFORMS: &str = "foxglove_msgs/msg/FrameTransforms";
/// Schema name of the images.
pub const RAW_IMAGE: &str = "foxglove_msgs/msg/RawImage";

/// The ros2msg text of `foxglove_msgs/msg/SceneUpdate` with its dependencies.
pub fn scene_update_schema() -> String {
    join(
        "foxglove_msgs/SceneEntityDeletion[] deletions\nfoxglove_msgs/SceneEntity[] entities\n",
        &[
            "MSG: foxglove_msgs/SceneEntityDeletion\nbuiltin_interfaces/Time timestamp\n\
             uint8 MATCHING_ID=0\nuint8 ALL=1\nuint8 type\nstring id\n",
            TIME,
            "MSG: foxglove_msgs/SceneEntity\nbuiltin_interfaces/Time timestamp\nstring frame_id\n\
             string id\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\n\
             foxglove_msgs/KeyValuePair[] metadata\nfoxglove_msgs/ArrowPrimitive[] arrows\n\
             foxglove_msgs/CubePrimitive[] cubes\nfoxglove_msgs/SpherePrimitive[] spheres\n\
             foxglove_msgs/CylinderPrimitive[] cylinders\nfoxglove_msgs/LinePrimitive[] lines\n\
             foxglove_msgs/TriangleListPrimitive[] triangles\nfoxglove_msgs/TextPrimitive[] texts\n\
             foxglove_msgs/ModelPrimitive[] models\n",
            DURATION,
            "MSG: foxglove_msgs/KeyValuePair\nstring key\nstring value\n",
            "MSG: foxglove_msgs/ArrowPrimitive\ngeometry_msgs/Pose pose\nfloat64 shaft_length\n\
             float64 shaft_diameter\nfloat64 head_length\nfloat64 head_diameter\n\
             foxglove_msgs/Color color\n",
            POSE,
            POINT,
            QUATERNION,
            COLOR,
            "MSG: foxglove_msgs/CubePrimitive\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\n\
             foxglove_msgs/Color color\n",
            VECTOR3,
            "MSG: foxglove_msgs/SpherePrimitive\ngeometry_msgs/Pose pose\n\
             geometry_msgs/Vector3 size\nfoxglove_msgs/Color color\n",
            "MSG: foxglove_msgs/CylinderPrimitive\ngeometry_msgs/Pose pose\n\
             geometry_msgs/Vector3 size\nfloat64 bottom_scale\nfloat64 top_scale\n\
             foxglove_msgs/Color color\n",
            "MSG: foxglove_msgs/LinePrimitive\nuint8 LINE_STRIP=0\nuint8 LINE_LOOP=1\n\
             uint8 LINE_LIST=2\nuint8 type\ngeometry_msgs/Pose pose\nfloat64 thickness\n\
             bool scale_invariant\ngeometry_msgs/Point[] points\nfoxglove_msgs/Color color\n\
             foxglove_msgs/Color[] colors\nuint32[] indices\n",
            "MSG: foxglove_msgs/TriangleListPrimitive\ngeometry_msgs/Pose pose\n\
             geometry_msgs/Point[] points\nfoxglove_msgs/Color color\n\
             foxglove_msgs/Color[] colors\nuint32[] indices\n",
            "MSG: foxglove_msgs/TextPrimitive\ngeometry_msgs/Pose pose\nbool billboard\n\
             float64 font_size\nbool scale_invariant\nfoxglove_msgs/Color color\nstring text\n",
            "MSG: foxglove_msgs/ModelPrimitive\ngeometry_msgs/Pose pose\n\
             geometry_msgs/Vector3 scale\nfoxglove_msgs/Color color\nbool override_color\n\
             string url\nstring media_type\nuint8[] data\n",
        ],
    )
}

/// The ros2msg text of `foxglove_msgs/msg/FrameTransforms` with its dependencies.
pub fn frame_transforms_schema() -> String {
    join(
        "foxglove_msgs/FrameTransform[] transforms\n",
        &[
            "MSG: foxglove_msgs/FrameTransform\nbuiltin_interfaces/Time timestamp\n\
             string parent_frame_id\nstring child_frame_id\ngeometry_msgs/Vector3 translation\n\
             geometry_msgs/Quaternion rotation\n",
            TIME,
            VECTOR3,
            QUATERNION,
        ],
    )
}

/// The ros2msg text of `foxglove_msgs/msg/RawImage` with its dependencies.
pub fn raw_image_schema() -> String {
    join(
        "builtin_interfaces/Time timestamp\nstring frame_id\nuint32 width\nuint32 height\n\
         string encoding\nuint32 step\nuint8[] data\n",
        &[TIME],
    )
}

/// The world frame every entity is expressed in.
pub const WORLD: &str = "world";

fn time(c: &mut Cdr, t_ns: u64) {
    c.i32((t_ns / 1_000_000_000) as i32);
    c.u32((t_ns % 1_000_000_000) as u32);
}

fn pose(c: &mut Cdr, p: [f32; 3], q: [f32; 4]) {
    c.f64s(&p.map(f64::from));
    c.f64s(&q.map(f64::from));
}

/// A `SceneUpdate` with one entity per box (id = the part's name), each one cube primitive,
/// encoded into `c` (emptied first: a dataset's scenes reuse one buffer).
pub(crate) fn scene_update(c: &mut Cdr, t_ns: u64, boxes: &[SceneBox]) {
    c.reset();
    c.u32(0); // deletions
    c.u32(boxes.len() as u32);
    let mut obstacle = 0;
    for b in boxes {
        time(c, t_ns);
        c.string(WORLD);
        // The fixed parts' names as they are: an owned id a box a step was 0.2 % of the job.
        if b.part == vfaug_worker::scene::Part::Obstacle {
            c.string(&format!("obstacle_{obstacle}"));
            obstacle += 1;
        } else {
            c.string(b.part.name());
        }
        time(c, 0); // lifetime 0: until replaced
        c.bool(false); // frame_locked
        c.u32(0); // metadata
        c.u32(0); // arrows
        c.u32(1); // cubes
        let r = b.pose.rotation;
        pose(c, b.pose.translation.to_array(), [r.x, r.y, r.z, r.w]);
        c.f64s(&(b.half * 2.0).to_array().map(f64::from));
        c.f64s(&b.part.color().map(f64::from));
        for _ in 0..6 {
            c.u32(0); // spheres, cylinders, lines, triangles, texts, models
        }
    }
}

/// `FrameTransforms`: world → `ee` (the end-effector point and yaw) and world → `cube`,
/// encoded into `c` (emptied first).
pub(crate) fn frame_transforms(c: &mut Cdr, t_ns: u64, o: &Observation) {
    let ee = vfaug_worker::scene::ee_pose(o);
    let r = ee.rotation;
    c.reset();
    c.u32(2);
    for (child, p, q) in [
        ("ee", o.ee_pos, [r.x, r.y, r.z, r.w]),
        ("cube", o.cube_pos, o.cube_quat),
    ] {
        time(c, t_ns);
        c.string(WORLD);
        c.string(child);
        pose(c, p, q);
    }
}

/// A `RawImage` of the RGB channels (`rgb8`) of a frame.
pub fn raw_rgb(t_ns: u64, frame_id: &str, f: &Frame) -> Vec<u8> {
    raw(
        t_ns,
        frame_id,
        f.width,
        f.height,
        "rgb8",
        f.width * 3,
        &f.rgb,
    )
}

/// A `RawImage` of the depth of a frame (`32FC1`, metres along the optical axis).
pub fn raw_depth(t_ns: u64, frame_id: &str, f: &Frame) -> Vec<u8> {
    let bytes: Vec<u8> = f.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
    raw(
        t_ns,
        frame_id,
        f.width,
        f.height,
        "32FC1",
        f.width * 4,
        &bytes,
    )
}

fn raw(t_ns: u64, frame_id: &str, w: u32, h: u32, enc: &str, step: u32, data: &[u8]) -> Vec<u8> {
    let mut c = Cdr::new();
    time(&mut c, t_ns);
    c.string(frame_id);
    c.u32(w);
    c.u32(h);
    c.string(enc);
    c.u32(step);
    c.u32(data.len() as u32);
    c.0.extend_from_slice(data);
    c.0
}
