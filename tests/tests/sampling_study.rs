//! `vfaug reproduce --study sampling --quick`: every strategy's dataset, MLP and DP, evaluated
//! under fixed steps and event triggers on really-perturbed episodes; the curve; the ablations.

use std::process::Command;
use vfaug_tests::{TempDir, bin, stderr};

#[test]
fn quick_sampling_study_compares_every_strategy_on_really_perturbed_episodes() {
    let dir = TempDir::new("study");
    let out = dir.join("s");
    let o = Command::new(bin("vfaug"))
        .args([
            "reproduce",
            "--study",
            "sampling",
            "--quick",
            "--workers",
            "2",
            // Small cells of MLPs: the test checks the study's shape, not its numbers. A
            // debug-build, one-epoch Diffusion Policy fails its episodes at the full horizon,
            // one after another (the default quick cells took 10 of CI's 90 minutes, and cells
            // of 2-4 episodes still over 9 minutes here); the DP's evaluation on the pool is
            // tested in policy_cli.rs (Table I's quick run and train-then-eval).
            "--min-perturbed",
            "2",
            "--max-episodes",
            "4",
            "--policies",
            "mlp",
            "--seeds",
            "2",
            "-q",
        ])
        .arg("--out")
        .arg(&out)
        // A debug-build Diffusion Policy episode takes seconds and a worker heartbeats between
        // items: the default 3 s hang timeout would restart it on the same item (policy_cli.rs).
        .env("VFAUG_HANG_TIMEOUT_MS", "30000")
        .output()
        .expect("run the study");
    assert!(o.status.success(), "study failed: {}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("Equal budget"), "{text}");
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).expect("results.json"))
            .expect("JSON");
    let equal = j["equal_budget"].as_array().expect("equal_budget");
    let mut strategies: Vec<&str> = equal
        .iter()
        .map(|e| e["strategy"].as_str().expect("strategy"))
        .collect();
    strategies.sort_unstable();
    strategies.dedup();
    assert_eq!(
        strategies,
        ["around", "object", "on-policy", "rnd", "uniform"],
        "every strategy and the baseline"
    );
    let mut triggers: Vec<&str> = equal
        .iter()
        .map(|e| e["trigger"].as_str().expect("trigger"))
        .collect();
    triggers.sort_unstable();
    triggers.dedup();
    for t in [
        "t=0",
        "t=30",
        "t=50",
        "t=70",
        "t=90",
        "pre-grasp",
        "grasp",
        "closing",
    ] {
        assert!(triggers.contains(&t), "trigger {t} missing: {triggers:?}");
    }
    for e in equal {
        for k in [
            "strategy",
            "dataset_size",
            "policy",
            "trigger",
            "episodes",
            "perturbed_episodes",
            "perturbed_success_rate",
            "ci_low",
            "ci_high",
            "seed",
            "transitions",
        ] {
            assert!(e.get(k).is_some(), "entry without {k}: {e}");
        }
        let (n, p) = (
            e["episodes"].as_u64().expect("n"),
            e["perturbed_episodes"].as_u64().expect("p"),
        );
        assert!(p <= n, "{e}");
        assert_eq!(e["policy"], "mlp", "{e}");
    }
    // Two training seeds per arm; the pooled cells sum them.
    let pooled = j["equal_budget_pooled"]
        .as_array()
        .expect("equal_budget_pooled");
    assert_eq!(equal.len(), 2 * pooled.len());
    for p in pooled {
        let same: Vec<_> = equal
            .iter()
            .filter(|e| e["strategy"] == p["strategy"] && e["trigger"] == p["trigger"])
            .collect();
        assert_eq!(same.len(), 2, "{p}");
        let sum = |k: &str| {
            same.iter()
                .map(|e| e[k].as_u64().expect("count"))
                .sum::<u64>()
        };
        assert_eq!(
            p["perturbed_episodes"].as_u64(),
            Some(sum("perturbed_episodes")),
            "{p}"
        );
        assert_eq!(p["seeds"].as_array().map(Vec::len), Some(2), "{p}");
    }
    // t = 0 perturbs every episode: the cube moves before anything happened.
    for e in equal.iter().filter(|e| e["trigger"] == "t=0") {
        assert_eq!(e["episodes"], e["perturbed_episodes"], "{e}");
    }
    let curve = j["curve"].as_array().expect("curve");
    assert!(curve.iter().any(|e| e["strategy"] == "rnd"));
    assert!(curve.iter().any(|e| e["strategy"] == "around"));
    // Every ablation is reported: evaluated at t = 70 and closing, or, when the ablated field
    // cannot label the budget's recoveries (no gating at all fails every grasp), as that
    // field's own count, without a policy (a study once ended there: "only 0 of 500 around
    // rollouts succeeded").
    let abl = j["ablations"].as_array().expect("ablations");
    for value in ["2", "none (no gating)"] {
        let of: Vec<_> = abl.iter().filter(|e| e["value"] == value).collect();
        match of.as_slice() {
            [e] => {
                assert_eq!(e["trained"], false, "{e}");
                assert!(
                    e["field_kept"].as_u64() < e["recoveries_wanted"].as_u64(),
                    "{e}"
                );
            }
            [a, b] => {
                assert_eq!(
                    (&a["trigger"], &b["trigger"]),
                    (&"t=70".into(), &"closing".into())
                );
            }
            other => panic!("ablation {value}: {other:?}"),
        }
    }
    for png in ["sampling_equal_budget.png", "sampling_curve.png"] {
        let b = std::fs::read(out.join(png)).expect("plot");
        assert!(b.starts_with(b"\x89PNG"), "{png}");
    }
    // The strategy is in each dataset's metadata.
    let ds = j["datasets"].as_array().expect("datasets");
    assert_eq!(ds.len(), 5);
    let object = ds
        .iter()
        .find(|d| d["strategy"] == "object")
        .expect("object");
    let path = object["path"].as_str().expect("path");
    let ins = Command::new(bin("vfaug"))
        .args(["inspect", path, "--json"])
        .output()
        .expect("inspect");
    assert!(ins.status.success(), "{}", stderr(&ins));
    assert!(
        String::from_utf8_lossy(&ins.stdout).contains("object"),
        "inspect shows the sampling strategy"
    );
}

/// `--dp-arms` names arms of the study; anything else is a usage error naming the flag and the
/// arms there are, before any work starts.
#[test]
fn unknown_dp_arm_is_a_usage_error_naming_the_arms() {
    let dir = TempDir::new("study-arms");
    let o = Command::new(bin("vfaug"))
        .args([
            "reproduce",
            "--study",
            "sampling",
            "--dp-arms",
            "object,random",
        ])
        .arg("--out")
        .arg(dir.join("s"))
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("--dp-arms") && err.contains("on-policy"),
        "{err}"
    );
    assert!(!dir.join("s").exists(), "nothing written");
}
