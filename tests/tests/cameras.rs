//! Camera observations: a camera-on dataset of a few episodes; its images in the MCAP file (read
//! by Python's mcap), the zarr export and the LeRobot export agree pixel for pixel, and they are
//! sane — the cube's pixels move when the cube moves (`tests/py/check_cameras.py`).

use vfaug_tests::{
    TempDir, generate_json, generate_small, last_json, path_str, python_check, python_with_mcap,
    stderr, vfaug, write_config,
};

#[test]
fn camera_dataset_images_are_sane_and_exported_exactly() {
    let dir = TempDir::new("cameras");
    let f = generate_small(
        &dir,
        "[dataset]\ndemos = 2\nrollouts = 1\n[dataset.cameras]\nenabled = true\n",
    );
    let i = vfaug(&["inspect", f.to_str().expect("utf-8"), "--json"]);
    assert!(i.status.success(), "{}", stderr(&i));
    let (le, z) = (dir.join("le"), dir.join("z"));
    for (fmt, o) in [("lerobot", &le), ("zarr", &z)] {
        let e = vfaug(&[
            "export",
            "--dataset",
            f.to_str().expect("utf-8"),
            "--format",
            fmt,
            "--out",
            o.to_str().expect("utf-8"),
        ]);
        assert!(e.status.success(), "{fmt}: {}", stderr(&e));
    }
    assert!(z.join("data/camera_scene_rgb/.zarray").exists());
    assert!(z.join("data/camera_wrist_depth/.zarray").exists());
    let Some(py) = python_with_mcap() else {
        eprintln!("skipped the Python readers: no VFAUG_PYTHON (.ci/run sets it)");
        return;
    };
    let p = python_check(
        &py,
        "check_cameras.py",
        &[&f, &le, &z],
        "camera check failed",
    );
    assert_eq!(p["episodes"], 3);
}

/// The images render on as many threads as the run has workers (in-process and in merge: the
/// node's cores; `--render-threads` sets it), the threads taking steps as they go; they are written in step order, so the file is the
/// in-process file whatever the split.
#[test]
fn camera_dataset_is_the_same_file_rendered_on_one_thread_or_on_a_pools_three() {
    let dir = TempDir::new("cameras-threads");
    let cfg = write_config(
        &dir,
        "c.toml",
        "[dataset]\ndemos = 3\nrollouts = 3\n[dataset.cameras]\nenabled = true\nwidth = 24\nheight = 20\n",
    );
    let one = ["--in-process", "--render-threads", "1"];
    let a = generate_json(&cfg, &dir.join("a"), "5", &one);
    let b = generate_json(&cfg, &dir.join("b"), "5", &["--workers", "3"]);
    assert_eq!(a["sha256"], b["sha256"], "{a}\n{b}");
    // In-process the images render on one thread a core unless told otherwise.
    let c = generate_json(&cfg, &dir.join("c"), "5", &["--in-process"]);
    assert_eq!(a["sha256"], c["sha256"], "{a}\n{c}");
    assert_eq!(a["transitions"], b["transitions"]);
    assert!(a["transitions"].as_u64().is_some_and(|n| n > 100), "{a}");
    // `merge` renders on the node's cores: two shards merge into the same file.
    for i in ["0", "1"] {
        let extra = ["--shard-index", i, "--shard-count", "2", "--in-process"];
        generate_json(&cfg, &dir.join(&format!("s{i}")), "5", &extra);
    }
    let (s0, s1, m) = (dir.join("s0"), dir.join("s1"), dir.join("m"));
    let merged = vfaug(&[
        "merge",
        path_str(&s0),
        path_str(&s1),
        "--out",
        path_str(&m),
        "--json",
    ]);
    assert!(merged.status.success(), "{}", stderr(&merged));
    assert_eq!(last_json(&merged)["sha256"], a["sha256"]);
}

#[test]
fn camera_config_is_validated() {
    let dir = TempDir::new("camera-cfg");
    let cfg = dir.join("c.toml");
    std::fs::write(&cfg, "[dataset.cameras]\nenabled = true\nwidth = 4\n").expect("cfg");
    let o = vfaug(&[
        "generate",
        "--config",
        cfg.to_str().expect("utf-8"),
        "--out",
        dir.join("g").to_str().expect("utf-8"),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("dataset.cameras.width"),
        "{}",
        stderr(&o)
    );
}
