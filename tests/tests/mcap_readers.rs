//! Real readers open vfaug's MCAP dataset: Python's `mcap` with `mcap-ros2-support` decodes every
//! message — episodes, steps, the Foxglove scene and frame transforms — the counts match the
//! file's own summary and vfaug's reader, and the scene's boxes sit where the observations put
//! the cube and the gripper.

use std::process::Command;
use vfaug_tests::{TempDir, last_json, python_with_mcap, stderr, vfaug};

const READ: &str = r#"
import sys, json, math, tomllib
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
with open(sys.argv[1], "rb") as f:
    r = make_reader(f, decoder_factories=[DecoderFactory()])
    s = r.get_summary()
    meta = {md.name: md.metadata for md in r.iter_metadata()}["vfaug"]
    g = tomllib.loads(meta["config_toml"])["task"]["gripper"]
    palm_z = -g["tip_below_ee"] + g["finger_size"][2] + 0.5 * g["palm_size"][2]
    episodes, steps, kept, scenes, tfs = 0, 0, 0, 0, 0
    sources = {}
    obs = None
    worst = 0.0
    for schema, channel, message, m in r.iter_decoded_messages():
        if channel.topic == "/vfaug/episode":
            episodes += 1
            kept += m.success
            sources[m.source] = sources.get(m.source, 0) + 1
        elif channel.topic == "/vfaug/step":
            steps += 1
            assert len(m.observation.ee_pos) == 3 and -1.0 <= m.action.grip <= 1.0
            obs, t_step = m.observation, message.log_time
        elif channel.topic == "/vfaug/scene":
            scenes += 1
            assert schema.name == "foxglove_msgs/msg/SceneUpdate" and message.log_time == t_step
            e = {x.id: x for x in m.entities}
            assert sorted(e) == ["cube", "finger_left", "finger_right", "palm", "table"], sorted(e)
            assert all(x.frame_id == "world" and len(x.cubes) == 1 for x in m.entities)
            c = e["cube"].cubes[0]
            assert [c.pose.position.x, c.pose.position.y, c.pose.position.z] == list(obs.cube_pos)
            q = c.pose.orientation
            assert max(abs(a - b) for a, b in zip([q.x, q.y, q.z, q.w], obs.cube_quat)) < 1e-6
            p = e["palm"].cubes[0].pose.position
            worst = max(worst, abs(p.x - obs.ee_pos[0]), abs(p.y - obs.ee_pos[1]),
                        abs(p.z - obs.ee_pos[2] - palm_z))
            l, rr = e["finger_left"].cubes[0], e["finger_right"].cubes[0]
            sep = math.dist([l.pose.position.x, l.pose.position.y, l.pose.position.z],
                            [rr.pose.position.x, rr.pose.position.y, rr.pose.position.z])
            worst = max(worst, abs(sep - (obs.gripper_opening + g["finger_size"][0])))
            assert abs(l.size.x - g["finger_size"][0]) < 1e-6
        elif channel.topic == "/tf":
            tfs += 1
            t = {x.child_frame_id: x for x in m.transforms}
            ee = t["ee"]
            assert ee.parent_frame_id == "world"
            assert [ee.translation.x, ee.translation.y, ee.translation.z] == list(obs.ee_pos)
            yaw = 2 * math.atan2(ee.rotation.z, ee.rotation.w)
            worst = max(worst, abs(math.cos(yaw) - obs.ee_yaw_cos_sin[0]),
                        abs(math.sin(yaw) - obs.ee_yaw_cos_sin[1]))
        else:
            raise AssertionError("unexpected topic " + channel.topic)
    print(json.dumps({"episodes": episodes, "steps": steps, "kept": kept, "sources": sources,
                      "scenes": scenes, "tfs": tfs, "worst": worst,
                      "message_count": s.statistics.message_count,
                      "meta_transitions": int(meta["transitions"])}))
"#;

#[test]
fn python_mcap_decodes_every_message() {
    let Some(py) = python_with_mcap() else {
        eprintln!("skipped: no Python with mcap (set VFAUG_PYTHON; .ci/run does)");
        return;
    };
    let dir = TempDir::new("mcap-py");
    let cfg = dir.join("c.toml");
    std::fs::write(&cfg, "[dataset]\ndemos = 5\nrollouts = 7\n").expect("cfg");
    let out = dir.join("g");
    let g = vfaug(&[
        "generate",
        "--config",
        cfg.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
        "--json",
        "-q",
    ]);
    assert!(g.status.success(), "{}", stderr(&g));
    let j = last_json(&g);
    let file = out.join("dataset.mcap");
    let r = Command::new(&py)
        .args(["-c", READ])
        .arg(&file)
        .output()
        .expect("python runs");
    assert!(r.status.success(), "python reader failed: {}", stderr(&r));
    let p = last_json(&r);
    assert_eq!(p["episodes"], 12);
    assert_eq!(p["kept"], 12);
    assert_eq!(p["sources"]["demo"], 5);
    assert_eq!(p["sources"]["field"], 7);
    assert_eq!(p["steps"], j["transitions"]);
    assert_eq!(p["scenes"], j["transitions"]);
    assert_eq!(p["tfs"], j["transitions"]);
    assert_eq!(p["meta_transitions"], j["transitions"]);
    // Positions are float32 observations widened exactly; the derived palm/finger poses agree
    // to float32 rounding.
    assert!(p["worst"].as_f64().expect("worst") < 1e-5, "{p}");
    assert_eq!(
        p["message_count"].as_u64().expect("n"),
        12 + 3 * j["transitions"].as_u64().expect("n")
    );
}
