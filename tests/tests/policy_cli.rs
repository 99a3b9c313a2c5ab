//! `vfaug train` and `vfaug eval` end to end: evaluation results are identical for any worker
//! count, and the reference controllers behave as expected.

use vfaug_tests::{TempDir, last_json, stderr, vfaug};

fn eval(model: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "eval",
        "--model",
        model,
        "--episodes",
        "6",
        "--perturb-steps",
        "0,30",
        "--seed",
        "3",
        "--json",
        "-q",
    ];
    args.extend_from_slice(extra);
    let o = vfaug(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    last_json(&o)["steps"].clone()
}

#[test]
fn train_then_eval_is_identical_for_any_worker_count() {
    let dir = TempDir::new("policy");
    let cfg = dir.join("c.toml");
    std::fs::write(&cfg, "[dataset]\ndemos = 6\nrollouts = 10\n").expect("cfg");
    let g = vfaug(&[
        "generate",
        "--config",
        cfg.to_str().expect("utf-8"),
        "--out",
        dir.join("g").to_str().expect("utf-8"),
        "-q",
    ]);
    assert!(g.status.success(), "{}", stderr(&g));
    let model = dir.join("m");
    let t = vfaug(&[
        "train",
        "--dataset",
        dir.join("g/dataset.mcap").to_str().expect("utf-8"),
        "--out",
        model.to_str().expect("utf-8"),
        "--epochs",
        "3",
        "--json",
        "-q",
    ]);
    assert!(t.status.success(), "{}", stderr(&t));
    let tj = last_json(&t);
    assert!(
        tj["final_loss"].as_f64().expect("loss") < tj["first_epoch_loss"].as_f64().expect("loss")
    );
    let m = model.to_str().expect("utf-8");
    let a = eval(m, &["--in-process"]);
    assert_eq!(a, eval(m, &["--workers", "1"]));
    assert_eq!(a, eval(m, &["--workers", "2"]));
    assert_eq!(a[0]["episodes"], 6);
}

#[test]
fn scripted_reference_succeeds_without_perturbation_and_eval_is_deterministic() {
    let a = eval("scripted", &["--workers", "2"]);
    assert_eq!(a[0]["success_rate"], 1.0, "{a}");
    assert_eq!(a, eval("scripted", &["--in-process"]));
}

#[test]
fn eval_rejects_a_missing_checkpoint() {
    let o = vfaug(&["eval", "--model", "/nonexistent/model", "--episodes", "1"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("/nonexistent/model"), "{}", stderr(&o));
}
