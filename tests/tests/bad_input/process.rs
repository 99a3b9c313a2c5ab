//! The worker binary (missing, another wire version) and command-line values out of range.

use crate::common::*;
use std::time::{Duration, Instant};
use vfaug_tests::TempDir;

// ---------------------------------------------------------------------------------------------
// Worker binaries

/// `vfaug generate` of the tiny config on `workers` pool workers into `dir/out`, with `env` set:
/// its output, its process id and the output directory.
fn generate_on_pool(
    dir: &TempDir,
    workers: &str,
    env: &[(&str, &str)],
) -> (std::process::Output, u32, std::path::PathBuf) {
    let cfg = config(dir, "c.toml", TINY);
    let out = dir.join("out");
    let (o, pid) = run_env(
        &[
            "generate",
            "--config",
            s(&cfg),
            "--out",
            s(&out),
            "--workers",
            workers,
            "-q",
        ],
        env,
    );
    (o, pid, out)
}

#[test]
fn worker_binary_missing() {
    let dir = TempDir::new("bi-noworker");
    let (o, _, out) = generate_on_pool(&dir, "1", &[("VFAUG_WORKER", "/nonexistent")]);
    fails(&o, 1, &["/nonexistent", "VFAUG_WORKER", "missing"]);
    assert!(tree(&out).is_empty(), "nothing written: {:?}", tree(&out));
}

/// The worker of another build: `VFAUG_TEST_WIRE_VERSION=99` makes `vfaug-worker` announce wire
/// version 99 in its READY message; the coordinator refuses it at the handshake and its worker
/// does not outlive it.
#[test]
fn worker_binary_of_another_wire_version() {
    if !vfaug_tests::has_test_hooks("worker_binary_of_another_wire_version") {
        return;
    }
    let dir = TempDir::new("bi-wire");
    let t0 = Instant::now();
    let (o, pid, out) = generate_on_pool(&dir, "1", &[("VFAUG_TEST_WIRE_VERSION", "99")]);
    fails(
        &o,
        1,
        &["the worker binary speaks wire version 99", "rebuild both"],
    );
    assert!(tree(&out).is_empty(), "nothing written: {:?}", tree(&out));
    assert!(t0.elapsed() < Duration::from_secs(60), "refused promptly");
    // Its worker (`--parent <pid>`) exits too.
    let parent = pid.to_string();
    let t1 = Instant::now();
    let workers_of = || -> Vec<u32> {
        let Ok(rd) = std::fs::read_dir("/proc") else {
            return Vec::new();
        };
        rd.flatten()
            .filter_map(|e| e.file_name().to_string_lossy().parse::<u32>().ok())
            .filter(|p| {
                let cmd = std::fs::read(format!("/proc/{p}/cmdline")).unwrap_or_default();
                let args: Vec<&[u8]> = cmd.split(|b| *b == 0).collect();
                args.first().is_some_and(|a| a.ends_with(b"vfaug-worker"))
                    && args
                        .windows(2)
                        .any(|w| w[0] == b"--parent" && w[1] == parent.as_bytes())
                    && vfaug_tests::alive(*p)
            })
            .collect()
    };
    while !workers_of().is_empty() && t1.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(workers_of().is_empty(), "workers left: {:?}", workers_of());
}

/// A worker that exits by itself on its shards (as one that cannot read the checkpoint it is
/// sent does, or a stale `vfaug-worker` of another build) was restarted forever: the run never
/// ended and printed the worker's message again and again. It now stops after three such exits
/// in a row, with the worker's own message and the reason, and writes nothing.
#[test]
fn worker_exiting_by_itself_mid_run_fails_the_run_instead_of_restarting_forever() {
    if !vfaug_tests::has_test_hooks(
        "worker_exiting_by_itself_mid_run_fails_the_run_instead_of_restarting_forever",
    ) {
        return;
    }
    let dir = TempDir::new("bi-selfexit");
    let t0 = Instant::now();
    let (o, _, out) = generate_on_pool(&dir, "2", &[("VFAUG_TEST_EXIT_ON_SHARD", "1")]);
    fails(
        &o,
        1,
        &[
            "exiting on shard",
            "exited by itself 3 times in a row without finishing a shard",
            "rebuild both",
        ],
    );
    assert!(tree(&out).is_empty(), "nothing written: {:?}", tree(&out));
    // Regression: the failed run left its --out behind, an empty directory.
    assert!(!out.exists(), "the --out this run created is gone again");
    assert!(t0.elapsed() < Duration::from_secs(60), "stopped promptly");
}

// ---------------------------------------------------------------------------------------------
// Command-line values

/// `vfaug generate` of a tiny job with the flags `bad`: a usage error (exit 2) whose message
/// holds `expect`, and nothing written.
fn generate_flag_fails(name: &str, bad: &[&str], expect: &[&str]) {
    let dir = TempDir::new(name);
    let cfg = config(&dir, "c.toml", TINY);
    let out = dir.join("out");
    let mut args = vec!["generate", "--config", s(&cfg), "--out", s(&out), "-q"];
    args.extend_from_slice(bad);
    fails(&run(&args), 2, expect);
    assert!(tree(&out).is_empty(), "nothing written: {:?}", tree(&out));
}

#[test]
fn flag_workers_zero() {
    generate_flag_fails(
        "bi-flag-workers",
        &["--workers", "0"],
        &["--workers must be at least 1"],
    );
}

#[test]
fn flag_render_threads_zero() {
    generate_flag_fails(
        "bi-flag-render-threads",
        &["--in-process", "--render-threads", "0"],
        &["'--render-threads <N>'", "0 is not in 1..=1024"],
    );
}

/// Commands that render no camera images do not take `--render-threads`: `eval` took it and
/// did nothing with it, and so did `demos` and `stress-policy` (`merge` ignored it too, and
/// now renders on that many threads).
#[test]
fn flag_render_threads_where_nothing_renders() {
    for cmd in ["eval", "demos", "stress-policy"] {
        let o = run(&[cmd, "--render-threads", "2"]);
        fails(&o, 2, &["unexpected argument '--render-threads'"]);
    }
}

#[test]
fn flag_serve_render_threads_zero() {
    let dir = TempDir::new("bi-flag-serve-render-threads");
    let state = dir.join("state");
    let o = run(&["serve", "--state-dir", s(&state), "--render-threads", "0"]);
    fails(&o, 2, &["'--render-threads <N>'", "0 is not in 1..=1024"]);
    assert!(!state.exists(), "no state directory made");
}

#[test]
fn flag_eval_episodes_zero() {
    let o = run(&[
        "eval",
        "--model",
        "scripted",
        "--episodes",
        "0",
        "--in-process",
        "-q",
    ]);
    fails(&o, 2, &["--episodes must be at least 1"]);
}

#[test]
fn flag_eval_perturb_step_past_horizon() {
    let o = run(&[
        "eval",
        "--model",
        "scripted",
        "--episodes",
        "1",
        "--perturb-steps",
        "0,500",
        "--in-process",
        "-q",
    ]);
    fails(
        &o,
        2,
        &["--perturb-steps 500", "must be below the horizon (200)"],
    );
}

#[test]
fn flag_shard_index_not_below_shard_count() {
    let dir = TempDir::new("bi-flag-shard");
    let cfg = config(&dir, "c.toml", TINY);
    let out = dir.join("out");
    let o = run(&[
        "generate",
        "--config",
        s(&cfg),
        "--out",
        s(&out),
        "--shard-index",
        "2",
        "--shard-count",
        "2",
        "--in-process",
        "-q",
    ]);
    fails(
        &o,
        2,
        &[
            "shard index 2 is out of range for 2 shards",
            "--shard-index/--shard-count",
            "indices are 0..1",
        ],
    );
    assert!(!out.exists(), "nothing written");
}

#[test]
fn flag_shard_count_zero() {
    let dir = TempDir::new("bi-flag-shard0");
    let out = dir.join("out");
    let o = run(&[
        "generate",
        "--out",
        s(&out),
        "--shard-index",
        "0",
        "--shard-count",
        "0",
        "--in-process",
        "-q",
    ]);
    fails(&o, 2, &["the shard count must be at least 1"]);
    assert!(!out.exists(), "nothing written");
}

#[test]
fn flag_train_epochs_zero() {
    let dir = TempDir::new("bi-flag-epochs");
    let out = dir.join("model");
    let o = run(&[
        "train",
        "--dataset",
        s(&fixtures().dataset),
        "--epochs",
        "0",
        "--out",
        s(&out),
        "-q",
    ]);
    fails(&o, 2, &["--epochs must be at least 1"]);
    assert!(!out.exists(), "nothing written");
}

#[test]
fn flag_train_snapshot_at_for_the_mlp_or_at_step_zero() {
    let dir = TempDir::new("bi-flag-snapshot");
    let out = dir.join("model");
    for (policy, at, want) in [
        ("mlp", "5", "--snapshot-at is for the Diffusion Policy"),
        ("dp", "0,5", "--snapshot-at steps must be at least 1"),
    ] {
        let o = run(&[
            "train",
            "--dataset",
            s(&fixtures().dataset),
            "--policy",
            policy,
            "--steps",
            "10",
            "--snapshot-at",
            at,
            "--out",
            s(&out),
            "-q",
        ]);
        fails(&o, 2, &[want]);
        assert!(!out.exists(), "nothing written");
    }
}

#[test]
fn flag_train_lr_not_a_learning_rate() {
    let dir = TempDir::new("bi-flag-lr");
    let out = dir.join("model");
    for lr in ["0", "-1e-3", "2", "nan"] {
        let flag = format!("--lr={lr}");
        let o = run(&[
            "train",
            "--dataset",
            s(&fixtures().dataset),
            &flag,
            "--out",
            s(&out),
            "-q",
        ]);
        fails(&o, 2, &["--lr must be a learning rate in (0, 1]"]);
        assert!(!out.exists(), "nothing written");
    }
}

#[test]
fn flag_demos_count_zero() {
    let dir = TempDir::new("bi-flag-count");
    let out = dir.join("demos.vfe");
    let o = run(&[
        "demos",
        "--count",
        "0",
        "--out",
        s(&out),
        "--in-process",
        "-q",
    ]);
    fails(&o, 2, &["--count must be at least 1"]);
    assert!(!out.exists(), "nothing written");
}

#[test]
fn flag_augment_needs_one_target() {
    let dir = TempDir::new("bi-flag-target");
    let out = dir.join("aug.mcap");
    let o = run(&[
        "augment",
        "--demos",
        s(&fixtures().demos),
        "--out",
        s(&out),
        "--in-process",
        "-q",
    ]);
    fails(&o, 2, &["give exactly one of --per-demo K or --total M"]);
    assert!(!out.exists(), "nothing written");
}

/// The studies' counts are checked once, in `commands::reproduce`, before any dataset is
/// generated: a 0 of any study, and the learning curve's too few points.
#[test]
fn reproduce_refuses_zero_counts_before_any_work() {
    let dir = TempDir::new("bi-reproduce-zero");
    let out = dir.join("study");
    for (study, flag, value, msg) in [
        ("table1", "--seeds", "0", "--seeds must be at least 1"),
        (
            "sampling",
            "--max-episodes",
            "0",
            "--max-episodes must be at least 1",
        ),
        (
            "table1",
            "--dp-steps",
            "0",
            "--dp-epochs must be at least 1",
        ),
        (
            "dp-curve",
            "--dp-steps",
            "4",
            "--dp-steps must be at least 8",
        ),
    ] {
        let o = run(&[
            "reproduce",
            "--study",
            study,
            "--quick",
            flag,
            value,
            "--out",
            s(&out),
            "-q",
        ]);
        fails(&o, 2, &[msg]);
        assert!(!out.exists(), "{study} {flag} {value}: nothing written");
    }
}
