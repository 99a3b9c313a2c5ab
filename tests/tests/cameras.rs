//! Camera observations: a camera-on dataset of a few episodes; its images in the MCAP file (read
//! by Python's mcap), the zarr export and the LeRobot export agree pixel for pixel, and they are
//! sane — the cube's pixels move when the cube moves (`tests/py/check_cameras.py`).

use vfaug_tests::{TempDir, generate_small, python_check, python_with_mcap, stderr, vfaug};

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
