//! The `vfaug` binary end to end: the sim summary, determinism across processes, and the exit
//! code and message of each rejected configuration.

use vfaug_tests::{TempDir, last_json, stderr, vfaug};

#[test]
fn sim_reports_grasp_quality_as_json() {
    let out = vfaug(&[
        "sim",
        "--episodes",
        "30",
        "--seed",
        "7",
        "--json",
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let j = last_json(&out);
    assert_eq!(j["episodes"], 30);
    assert_eq!(j["successes"], 30);
    assert!(j["success_rate"].as_f64().expect("rate") >= 0.99);
    assert!(j["max_slip_mm"].as_f64().expect("slip") < 2.0);
    assert!(j["max_penetration_mm"].as_f64().expect("pen") < 2.0);
    assert!(j["control_steps_per_s"].as_f64().expect("rate") > 0.0);
}

#[test]
fn same_seed_same_state_hash_across_processes() {
    let run = |seed: &str| {
        let out = vfaug(&["sim", "--episodes", "5", "--seed", seed, "--json", "-q"]);
        assert!(out.status.success(), "{}", stderr(&out));
        last_json(&out)["state_hash"].clone()
    };
    let (a, b, c) = (run("11"), run("11"), run("12"));
    assert_eq!(a, b, "two processes, same seed");
    assert_ne!(a, c, "another seed must give another state");
}

fn rejected(toml: &str, field: &str) {
    let dir = TempDir::new("badcfg");
    let f = dir.join("bad.toml");
    std::fs::write(&f, toml).expect("write config");
    let out = vfaug(&[
        "sim",
        "--episodes",
        "1",
        "--config",
        f.to_str().expect("utf-8 path"),
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "exit code for {toml:?}: {}",
        stderr(&out)
    );
    let err = stderr(&out);
    assert!(
        err.contains(field),
        "message for {toml:?} should name {field}: {err}"
    );
}

#[test]
fn bad_config_non_positive_mass() {
    rejected("[task.cube]\nmass = 0.0\n", "task.cube.mass");
}

#[test]
fn bad_config_negative_size() {
    rejected("[task.cube]\nsize = -0.05\n", "task.cube.size");
}

#[test]
fn bad_config_non_positive_control_rate() {
    rejected("[task]\ncontrol_hz = 0.0\n", "task.control_hz");
}

#[test]
fn bad_config_nan_and_inf() {
    rejected(
        "[task.gripper]\nmax_force = nan\n",
        "task.gripper.max_force",
    );
    rejected("[task.cube]\nfriction = inf\n", "task.cube.friction");
}

#[test]
fn bad_config_empty_workspace() {
    rejected(
        "[task.workspace]\nmin = [-0.25, -0.25, 0.5]\n",
        "task.workspace.max[2]",
    );
}

#[test]
fn bad_config_cube_area_outside_workspace() {
    rejected(
        "[task.cube]\narea_center = [0.2, 0.0]\n",
        "task.cube.area_half[0]",
    );
}

#[test]
fn bad_config_unknown_field_and_wrong_type() {
    rejected("[task.cube]\ncolour = \"red\"\n", "colour");
    rejected("[task]\nhorizon = \"long\"\n", "horizon");
    rejected("[task\n", "bad.toml");
}

#[test]
fn missing_config_file_is_a_config_error() {
    let out = vfaug(&["sim", "--config", "/nonexistent/vfaug.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("/nonexistent/vfaug.toml"));
}

#[test]
fn default_config_prints_and_loads_back() {
    let out = vfaug(&["default-config"]);
    assert!(out.status.success());
    let dir = TempDir::new("defcfg");
    let f = dir.join("default.toml");
    std::fs::write(&f, &out.stdout).expect("write");
    let run = vfaug(&[
        "sim",
        "--episodes",
        "1",
        "-q",
        "--config",
        f.to_str().expect("utf-8"),
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
}

/// A golden hash, committed: CI on another machine must reproduce this run bit for bit
/// (rapier's `enhanced-determinism` plus our own transcendentals through libm). The default
/// physics (120 Hz) and the previous one, kept as deploy/configs/precise-physics.toml, whose
/// hash has not changed since it was the default.
#[test]
fn golden_state_hash_is_stable_across_machines() {
    let out = vfaug(&["sim", "--episodes", "5", "--seed", "11", "--json", "-q"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(last_json(&out)["state_hash"], "dd877604bc2dc557");
    let precise = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/configs/precise-physics.toml"
    );
    let out = vfaug(&[
        "sim",
        "--episodes",
        "5",
        "--seed",
        "11",
        "--json",
        "-q",
        "--config",
        precise,
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(last_json(&out)["state_hash"], "577c9b94ad295527");
}
