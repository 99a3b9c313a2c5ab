//! Real readers open vfaug's MCAP dataset: Python's `mcap` with `mcap-ros2-support` decodes every
//! message, and the counts match the file's own summary and vfaug's reader.

use std::process::Command;
use vfaug_tests::{TempDir, last_json, python_with_mcap, stderr, vfaug};

const READ: &str = r#"
import sys, json
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
with open(sys.argv[1], "rb") as f:
    r = make_reader(f, decoder_factories=[DecoderFactory()])
    s = r.get_summary()
    episodes, steps, kept = 0, 0, 0
    sources = {}
    for schema, channel, message, m in r.iter_decoded_messages():
        if channel.topic == "/vfaug/episode":
            episodes += 1
            kept += m.success
            sources[m.source] = sources.get(m.source, 0) + 1
        else:
            steps += 1
            assert len(m.observation.ee_pos) == 3 and -1.0 <= m.action.grip <= 1.0
    meta = {md.name: md.metadata for md in r.iter_metadata()}["vfaug"]
    print(json.dumps({"episodes": episodes, "steps": steps, "kept": kept, "sources": sources,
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
    assert_eq!(p["meta_transitions"], j["transitions"]);
    assert_eq!(
        p["message_count"].as_u64().expect("n"),
        12 + j["transitions"].as_u64().expect("n")
    );
}
