//! `vfaug train` and `vfaug eval` end to end: evaluation results are identical for any worker
//! count, and the reference controllers behave as expected.

use std::process::{Command, Output};
use vfaug_tests::{TempDir, bin, generate_small, last_json, stderr};

/// Runs `vfaug` with a hang timeout long enough for one evaluation episode of a debug-build
/// Diffusion Policy (2.3 s measured unloaded, more on a busy 2-core machine; a worker heartbeats
/// between items, and the default 3 s made the pool restart it on the same item over and over).
/// These tests are about the policies; hang detection has its own tests (`pool.rs`, `stress.rs`).
fn vfaug(args: &[&str]) -> Output {
    Command::new(bin("vfaug"))
        .args(args)
        .env("VFAUG_HANG_TIMEOUT_MS", "30000")
        .output()
        .expect("spawning vfaug")
}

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
    // The steps alone unless the test names its triggers (the default adds all three).
    if !extra.contains(&"--triggers") {
        args.push("--triggers");
    }
    args.extend_from_slice(extra);
    let o = vfaug(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    last_json(&o)["steps"].clone()
}

#[test]
fn train_then_eval_is_identical_for_any_worker_count() {
    let dir = TempDir::new("policy");
    let dataset = generate_small(&dir, "[dataset]\ndemos = 6\nrollouts = 10\n");
    let train = |out: &std::path::Path, class: &str, epochs: &str, extra: &[&str]| {
        let mut args = vec![
            "train",
            "--dataset",
            dataset.to_str().expect("utf-8"),
            "--policy",
            class,
            "--out",
            out.to_str().expect("utf-8"),
            "--epochs",
            epochs,
            "--json",
            "-q",
        ];
        args.extend_from_slice(extra);
        let t = vfaug(&args);
        assert!(t.status.success(), "{}", stderr(&t));
        last_json(&t)
    };
    // The DP's default (residual MLP, history jumps) and the paper's U-Net. They re-plan every
    // 8 actions, not every action as by default: a debug-build plan costs about a second, and
    // the identity across worker counts does not depend on how often it runs.
    for (name, class, epochs, extra) in [
        ("mlp", "mlp", "3", &[][..]),
        ("dp", "dp", "2", &["--action-horizon", "8"][..]),
        (
            "dp-unet",
            "dp",
            "2",
            &["--denoiser", "unet", "--action-horizon", "8"][..],
        ),
    ] {
        let model = dir.join(name);
        let tj = train(&model, class, epochs, extra);
        assert_eq!(tj["policy"], class);
        if class == "dp" {
            let want = if name == "dp" { "resmlp" } else { "unet" };
            assert_eq!(tj["dp"]["denoiser"], want, "{tj}");
        }
        assert!(
            tj["final_loss"].as_f64().expect("loss")
                < tj["first_epoch_loss"].as_f64().expect("loss"),
            "{class}: {tj}"
        );
        let m = model.to_str().expect("utf-8");
        let a = eval(m, &["--in-process"]);
        assert_eq!(a, eval(m, &["--workers", "1"]), "{class}");
        assert_eq!(a, eval(m, &["--workers", "2"]), "{class}");
        assert_eq!(a[0]["episodes"], 6);
    }
    // `eval --action-horizon` on a checkpoint is the checkpoint trained with that horizon.
    let ah2 = dir.join("dp-ah2");
    train(&ah2, "dp", "2", &["--action-horizon", "2"]);
    let dp = dir.join("dp");
    let dp = dp.to_str().expect("utf-8");
    assert_eq!(
        eval(dp, &["--in-process", "--action-horizon", "2"]),
        eval(ah2.to_str().expect("utf-8"), &["--in-process"])
    );
    let mlp = dir.join("mlp");
    let o = vfaug(&[
        "eval",
        "--model",
        mlp.to_str().expect("utf-8"),
        "--action-horizon",
        "2",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("no action horizon"), "{}", stderr(&o));
}

/// `vfaug train --snapshot-at`: the EMA weights after each listed step, each a checkpoint
/// `eval` loads; the one at the last step is the final model, byte for byte (the same weights
/// used to give files with different hashes: burn wrote its metadata in HashMap order).
#[test]
fn train_snapshot_at_saves_a_checkpoint_at_each_listed_step_byte_identical_at_the_last() {
    let dir = TempDir::new("policy-snap");
    let dataset = generate_small(&dir, "[dataset]\ndemos = 3\nrollouts = 3\n");
    let out = dir.join("dp");
    let t = vfaug(&[
        "train",
        "--dataset",
        dataset.to_str().expect("utf-8"),
        "--policy",
        "dp",
        "--steps",
        "6",
        "--snapshot-at",
        "2,6,99",
        "--lr",
        "5e-4",
        "--out",
        out.to_str().expect("utf-8"),
        "-q",
    ]);
    assert!(t.status.success(), "{}", stderr(&t));
    let read = |p: std::path::PathBuf| {
        std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    };
    for step in [2, 6] {
        let snap = out.join("snapshots").join(step.to_string());
        let side: serde_json::Value =
            serde_json::from_slice(&read(snap.join("policy.json"))).expect("sidecar");
        assert_eq!(side["stats"]["steps"], step, "{side}");
        assert_eq!(
            side["train"]["lr"], 5e-4,
            "--lr is the one trained with: {side}"
        );
        let e = eval(
            snap.to_str().expect("utf-8"),
            &["--in-process", "--action-horizon", "8"],
        );
        assert_eq!(e[0]["episodes"], 6);
    }
    assert!(
        !out.join("snapshots").join("99").exists(),
        "past the run's last step"
    );
    assert_eq!(
        read(out.join("snapshots").join("6").join("model.safetensors")),
        read(out.join("model.safetensors")),
        "the last step's snapshot is the final model"
    );
}

#[test]
fn scripted_reference_succeeds_without_perturbation_and_eval_is_deterministic() {
    let a = eval("scripted", &["--workers", "2"]);
    assert_eq!(a[0]["success_rate"], 1.0, "{a}");
    assert_eq!(a, eval("scripted", &["--in-process"]));
}

/// `vfaug eval` with no cell flags ran t = 0, 30, 70 only, while the event triggers are the
/// protocol's primary metric: the defaults a newcomer met were not the ones that matter.
#[test]
fn eval_defaults_to_the_fixed_steps_and_the_event_triggers() {
    let cells = |extra: &[&str]| -> Vec<String> {
        let mut args = vec![
            "eval",
            "--model",
            "scripted",
            "--episodes",
            "2",
            "--json",
            "-q",
        ];
        args.extend_from_slice(extra);
        let o = vfaug(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        last_json(&o)["steps"]
            .as_array()
            .expect("steps")
            .iter()
            .map(|c| c["trigger"].as_str().expect("trigger").to_string())
            .collect()
    };
    assert_eq!(
        cells(&[]),
        ["t=0", "t=30", "t=70", "pre-grasp", "grasp", "closing"]
    );
    // The earlier default stays one flag away, and so do the triggers alone.
    assert_eq!(cells(&["--triggers"]), ["t=0", "t=30", "t=70"]);
    assert_eq!(
        cells(&["--perturb-steps"]),
        ["pre-grasp", "grasp", "closing"]
    );
}

#[test]
fn train_rejects_bad_dp_choices_by_flag() {
    let dir = TempDir::new("dp-flags");
    // The flags are checked before the dataset is read.
    let dataset = dir.join("never-read.mcap");
    let d = dataset.to_str().expect("utf-8");
    let out = dir.join("m");
    let o = out.to_str().expect("utf-8");
    for (flag, value, says) in [
        (
            "--history-jump",
            "1.5",
            "--history-jump 1.5 must be in [0, 1]",
        ),
        ("--action-horizon", "17", "17 is not in 1..=16"),
        ("--denoiser", "transformer", "transformer"),
    ] {
        let r = vfaug(&[
            "train",
            "--dataset",
            d,
            "--policy",
            "dp",
            "--out",
            o,
            flag,
            value,
        ]);
        assert_eq!(r.status.code(), Some(2), "{flag} {value} is a usage error");
        assert!(stderr(&r).contains(says), "{flag}: {}", stderr(&r));
        assert!(
            !out.join("policy.json").exists(),
            "nothing written for {flag}"
        );
    }
}

/// The DP learning-curve study, quick: every arm's snapshots evaluated at t = 0 and the grasp
/// trigger, action horizons 8 and 4 on the last, results.json and the plot.
#[test]
fn dp_curve_quick_evaluates_every_snapshot_and_every_action_horizon() {
    let dir = TempDir::new("dp-curve");
    let out = dir.join("c");
    let o = vfaug(&[
        "reproduce",
        "--study",
        "dp-curve",
        "--quick",
        "--dp-steps",
        "8",
        "--episodes",
        "2",
        // The snapshots at horizon 8 (cheap in a debug build); 4 and 1 are measured on copies.
        "--action-horizon",
        "8",
        "--out",
        out.to_str().expect("utf-8"),
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).expect("results"))
            .expect("JSON");
    assert_eq!(r["snapshots"], serde_json::json!([1, 2, 4, 8]));
    let arms = r["arms"].as_array().expect("arms");
    let names: Vec<&str> = arms.iter().filter_map(|a| a["arm"].as_str()).collect();
    assert_eq!(names, ["unet", "resmlp", "resmlp+jump"]);
    for a in arms {
        let points = a["points"].as_array().expect("points");
        assert_eq!(points.len(), 4, "{a}");
        for p in points {
            let cells = p["cells"].as_array().expect("cells");
            let triggers: Vec<&str> = cells.iter().filter_map(|c| c["trigger"].as_str()).collect();
            assert_eq!(triggers, ["t=0", "grasp"]);
            assert!(cells.iter().all(|c| c["episodes"] == 2), "{p}");
            let snap = out
                .join("models")
                .join(a["arm"].as_str().expect("arm"))
                .join("snapshots")
                .join(p["step"].to_string());
            assert!(snap.join("policy.json").exists(), "{}", snap.display());
        }
        let hs: Vec<u64> = a["action_horizons"]
            .as_array()
            .expect("horizons")
            .iter()
            .filter_map(|h| h["action_horizon"].as_u64())
            .collect();
        assert_eq!(hs, [8, 4, 1]);
        assert!(a["seconds_per_step"].as_f64().expect("s/step") > 0.0);
    }
    let png = std::fs::read(out.join("dp_curve.png")).expect("plot");
    assert_eq!(&png[..4], b"\x89PNG");
}

#[test]
fn eval_rejects_a_missing_checkpoint() {
    let o = vfaug(&["eval", "--model", "/nonexistent/model", "--episodes", "1"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("/nonexistent/model"), "{}", stderr(&o));
}

/// The quick reproduction runs end to end: three datasets, an MLP on each, the references,
/// results.json with one entry per cell, and the plot.
#[test]
fn reproduce_quick_writes_every_cell_and_the_plot() {
    let dir = TempDir::new("reproduce");
    let out = dir.join("r");
    let o = vfaug(&[
        "reproduce",
        "--quick",
        "--min-perturbed",
        "6",
        "--max-episodes",
        "20",
        "--epochs",
        "2",
        "--dp-epochs",
        "1",
        "--seeds",
        "2",
        "--policies",
        "mlp",
        "--out",
        out.to_str().expect("utf-8"),
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("Table I"), "{text}");
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).expect("results"))
            .expect("JSON");
    let cells = r["cells"].as_array().expect("cells");
    let pooled = r["pooled"].as_array().expect("pooled");
    // 3 datasets × MLP × 2 training seeds + scripted + field, at 3 steps and 3 event triggers
    // each; pooled over the seeds: 3 + 2 rows. (The DP's training and evaluation on the pool
    // are `train_then_eval_is_identical_for_any_worker_count`'s.)
    let triggers = ["t=0", "t=30", "t=70", "pre-grasp", "grasp", "closing"];
    assert_eq!(cells.len(), (3 * 2 + 2) * triggers.len());
    assert_eq!(pooled.len(), (3 + 2) * triggers.len());
    let policy = "mlp";
    for dataset in ["w/o aug", "w/ aug", "rnd"] {
        let of = |c: &&serde_json::Value| c["policy"] == policy && c["dataset"] == dataset;
        let per_seed: Vec<_> = cells.iter().filter(of).collect();
        assert_eq!(per_seed.len(), 2 * triggers.len(), "{policy} on {dataset}");
        let mut seeds: Vec<u64> = per_seed
            .iter()
            .map(|c| c["seed"].as_u64().expect("seed"))
            .collect();
        seeds.dedup();
        assert_eq!(seeds.len(), 2, "two training seeds: {seeds:?}");
        assert!(
            per_seed
                .iter()
                .all(|c| c["transitions"].as_u64().expect("transitions") > 0)
        );
        let pool: Vec<_> = pooled.iter().filter(of).collect();
        assert_eq!(pool.len(), triggers.len());
        for p in pool {
            // The pooled cell sums its seeds' cells.
            let same: Vec<_> = per_seed
                .iter()
                .filter(|c| c["trigger"] == p["trigger"])
                .collect();
            assert_eq!(same.len(), 2);
            let sum = |k: &str| {
                same.iter()
                    .map(|c| c[k].as_u64().expect("count"))
                    .sum::<u64>()
            };
            assert_eq!(p["episodes"].as_u64(), Some(sum("episodes")));
            assert_eq!(p["successes"].as_u64(), Some(sum("successes")));
            assert_eq!(p["seeds"].as_array().map(Vec::len), Some(2));
        }
    }
    for c in cells {
        for k in [
            "dataset",
            "policy",
            "step",
            "episodes",
            "success_rate",
            "ci_low",
            "ci_high",
            "perturbed_episodes",
            "perturbed_success_rate",
        ] {
            assert!(c.get(k).is_some(), "{k} missing in {c}");
        }
        // Each seed's cell ran until the seeds together held 6 really perturbed episodes (3 a
        // seed, 6 for the reference controllers), or to its cap of 20 episodes.
        let (n, k) = (c["episodes"].as_u64(), c["perturbed_episodes"].as_u64());
        let want = if c["dataset"] == "reference" { 6 } else { 3 };
        assert!(
            matches!((n, k), (Some(n), Some(k)) if n <= 20 && (k >= want || n == 20)),
            "{c}"
        );
        assert!(triggers.iter().any(|t| c["trigger"] == *t), "{c}");
    }
    let png = std::fs::read(out.join("table1.png")).expect("plot");
    assert_eq!(&png[..4], b"\x89PNG");

    // Again with --reuse-models: no training, the same models, so the same cells.
    let again = |epochs: &str, extra: &[&str]| {
        let mut args = vec![
            "reproduce",
            "--quick",
            "--min-perturbed",
            "6",
            "--max-episodes",
            "20",
            "--epochs",
            epochs,
            "--seeds",
            "2",
            "--policies",
            "mlp",
            "--out",
            out.to_str().expect("utf-8"),
            "--reuse-models",
            "-q",
        ];
        args.extend_from_slice(extra);
        vfaug(&args)
    };
    let o = again("2", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r2: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).expect("results"))
            .expect("JSON");
    assert_eq!(r2["cells"], r["cells"]);
    let training = r2["training"].as_array().expect("training");
    assert_eq!(training.len(), 6);
    for t in training {
        assert_eq!(t["train"]["reused"], true, "{t}");
    }
    // A model trained with other settings is refused, not overwritten.
    let o = again("2", &["--seed", "5"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("trained on another dataset"),
        "{}",
        stderr(&o)
    );
    let o = again("3", &[]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("with other training settings"),
        "{}",
        stderr(&o)
    );
}

/// `eval --trace DIR` runs the very episodes of the untraced evaluation: the same outcomes,
/// episode by episode, with one observation and one action per control step run, and it never
/// writes over an earlier trace.
#[test]
fn trace_holds_every_step_of_the_episodes_eval_runs() {
    let dir = TempDir::new("trace");
    let trace = dir.join("trace");
    let t = trace.to_str().expect("utf-8");
    let extra = ["--triggers", "pre-grasp", "--per-episode"];
    let plain = eval("field", &[&extra[..], &["--workers", "2"]].concat());
    let traced = eval("field", &[&extra[..], &["--trace", t]].concat());
    assert_eq!(plain, traced);
    let layout: serde_json::Value =
        serde_json::from_slice(&std::fs::read(trace.join("layout.json")).expect("layout.json"))
            .expect("layout.json is JSON");
    let width = |k: &str| -> usize {
        layout[k]
            .as_array()
            .expect("fields")
            .iter()
            .map(|f| f[2].as_u64().expect("length") as usize)
            .sum()
    };
    let (obs_dim, act_dim) = (width("observation_fields"), width("action_fields"));
    for (cell, file) in
        plain
            .as_array()
            .expect("cells")
            .iter()
            .zip(["t0.jsonl", "t30.jsonl", "pre-grasp.jsonl"])
    {
        let text = std::fs::read_to_string(trace.join(file)).expect(file);
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).expect("a JSON line"))
            .collect();
        let want = cell["per_episode"].as_array().expect("per_episode");
        assert_eq!(lines.len(), want.len(), "{file}");
        for (l, w) in lines.iter().zip(want) {
            for k in [
                "index",
                "success",
                "perturbed",
                "phase",
                "fired_at",
                "steps",
            ] {
                assert_eq!(l[k], w[k], "{file}: {k}");
            }
            let steps = l["steps"].as_u64().expect("steps") as usize;
            let (obs, act) = (
                l["obs"].as_array().expect("obs"),
                l["actions"].as_array().expect("actions"),
            );
            assert_eq!((obs.len(), act.len()), (steps, steps), "{file}");
            assert!(
                obs.iter()
                    .all(|o| o.as_array().expect("row").len() == obs_dim)
            );
            assert!(
                act.iter()
                    .all(|a| a.as_array().expect("row").len() == act_dim)
            );
            // The observation of the step the re-placement fires at shows the cube moved
            // (`cube_pos` is at 6..9; a fresh pose is at least centimetres away).
            if let (true, Some(f @ 1..)) = (l["perturbed"] == true, l["fired_at"].as_u64()) {
                let f = f as usize;
                let cube = |t: usize| -> Vec<f64> {
                    (6..9).map(|j| obs[t][j].as_f64().expect("float")).collect()
                };
                let (a, b) = (cube(f - 1), cube(f));
                let d = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| (x - y).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!(d > 0.01, "{file}: the cube moved {d} m at step {f}");
            }
        }
    }
    let o = vfaug(&[
        "eval",
        "--model",
        "field",
        "--episodes",
        "1",
        "--perturb-steps",
        "0",
        "--trace",
        t,
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not empty"), "{}", stderr(&o));
}
