//! Configuration files: malformed, mistyped, out of range, unknown, missing.

use crate::common::*;
use vfaug_tests::TempDir;

// Configuration files

#[test]
fn config_malformed_toml() {
    let err = config_case(
        "bi-cfg-syntax",
        "[dataset\ndemos = 2\n",
        &["invalid config", "bad.toml", "TOML parse error", "line 1"],
    );
    assert!(err.contains("[dataset"), "shows the line: {err}");
}

#[test]
fn config_wrong_type() {
    config_case(
        "bi-cfg-type",
        "[dataset]\ndemos = \"two\"\n",
        &["invalid config", "bad.toml", "demos", "invalid type", "u64"],
    );
}

#[test]
fn config_out_of_range_value() {
    config_case(
        "bi-cfg-range",
        "[field]\nuniform_share = 1.5\n",
        &[
            "invalid config value",
            "`field.uniform_share` = 1.5",
            "expected a finite number in [0, 1]",
        ],
    );
}

#[test]
fn config_object_late_share_out_of_range() {
    config_case(
        "bi-cfg-late",
        "[field]\nobject_late_share = -0.1\n",
        &[
            "`field.object_late_share` = -0.1",
            "expected a finite number in [0, 1]",
        ],
    );
}

#[test]
fn config_nan_value() {
    config_case(
        "bi-cfg-nan",
        "[task.cube]\nmass = nan\n",
        &[
            "`task.cube.mass` = NaN",
            "expected a finite number in (0, 100]",
        ],
    );
}

#[test]
fn config_inf_value() {
    config_case(
        "bi-cfg-inf",
        "[field]\nalpha = inf\n",
        &[
            "`field.alpha` = inf",
            "expected a finite number in (0, 1000]",
        ],
    );
}

#[test]
fn config_unknown_field() {
    config_case(
        "bi-cfg-unknown",
        "[dataset]\ndemoss = 2\n",
        &[
            "bad.toml",
            "unknown field `demoss`",
            "expected one of",
            "`demos`",
        ],
    );
}

#[test]
fn config_file_missing() {
    let dir = TempDir::new("bi-cfg-missing");
    let cfg = dir.join("nonexistent.toml");
    let before = tree(&dir.0);
    fails(
        &generate_with(&dir, &cfg),
        2,
        &[
            "cannot read config file",
            s(&cfg),
            "No such file or directory",
        ],
    );
    unchanged(&dir.0, &before);
}
