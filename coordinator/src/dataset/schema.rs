//! The dataset's topics and ros2msg schemas, generated from the observation and action layouts.

use vfaug_protocol::{Action, Observation};
use vfaug_worker::render::CameraId;

/// Version of the MCAP dataset layout: 2 added the scene, frame transforms and cameras.
pub const DATASET_VERSION: u32 = 2;
/// Oldest dataset version this build reads (version 1 files are version 2 without the scene).
pub const OLDEST_DATASET_VERSION: u32 = 1;
/// Topic of the per-episode messages.
pub const EPISODE_TOPIC: &str = "/vfaug/episode";
/// Topic of the per-step messages.
pub const STEP_TOPIC: &str = "/vfaug/step";
/// Topic of the 3D scene (`foxglove_msgs/msg/SceneUpdate`), one message per step.
pub const SCENE_TOPIC: &str = "/vfaug/scene";
/// Topic of the frame transforms (`foxglove_msgs/msg/FrameTransforms`), one message per step.
pub const TF_TOPIC: &str = "/tf";

/// Topic of a camera stream: `/vfaug/camera/<scene|wrist>/<rgb|depth>`.
pub fn camera_topic(id: CameraId, kind: &str) -> String {
    format!("/vfaug/camera/{}/{kind}", id.name())
}

/// Frame id of a camera's images.
pub fn camera_frame(id: CameraId) -> String {
    format!("camera_{}", id.name())
}
pub(crate) const GAP_NS: u64 = 1_000_000_000;

pub(crate) fn ros2_type(len: usize) -> String {
    if len == 1 {
        "float32".into()
    } else {
        format!("float32[{len}]")
    }
}

/// The ros2msg definition of `vfaug_msgs/msg/Step`, generated from the layouts.
pub fn step_schema() -> String {
    let mut s = String::from(
        "# One control step of an episode: the observation before it and the action taken.\n\
         uint32 episode\nuint32 step\nvfaug_msgs/Observation observation\nvfaug_msgs/Action action\n",
    );
    s.push_str(
        "================================================================================\n",
    );
    s.push_str("MSG: vfaug_msgs/Observation\n");
    for (name, _, len) in Observation::FIELDS {
        s.push_str(&format!("{} {name}\n", ros2_type(len)));
    }
    s.push_str(
        "================================================================================\n",
    );
    s.push_str("MSG: vfaug_msgs/Action\n");
    for (name, _, len) in Action::FIELDS {
        s.push_str(&format!("{} {name}\n", ros2_type(len)));
    }
    s
}

/// The ros2msg definition of `vfaug_msgs/msg/Episode`.
pub const EPISODE_SCHEMA: &str = "# One episode's metadata.\n\
uint32 index\n\
string source\n\
uint64 demo_id\n\
uint32 k\n\
uint64 seed\n\
bool success\n\
uint32 length\n\
# ee position (3), ee yaw, gripper opening, cube x, y, yaw at the start\n\
float32[8] init\n";
