//! Shards across machines: `generate --shard-index I --shard-count N` slices, `merge` back into
//! the unsharded file byte for byte, `verify`, and the refusals (missing, duplicated, foreign or
//! damaged shards).

use std::process::Command;
use vfaug_tests::path_str as s;
use vfaug_tests::{TempDir, bin, copy_dir, generate_json, last_json, stderr, vfaug};

/// 6 demos + 10 rollouts: the rollouts' planned range (19 items) divides by neither 3 nor 7.
const SMALL: &str = "[dataset]\ndemos = 6\nrollouts = 10\nrnd_demos = 5\n";

fn generate(dir: &TempDir, out: &str, extra: &[&str]) -> serde_json::Value {
    generate_json(&dir.join("small.toml"), &dir.join(out), "5", extra)
}

fn merge(dir: &TempDir, shards: &[&str], out: &str) -> std::process::Output {
    let mut args: Vec<String> = vec!["merge".into()];
    args.extend(shards.iter().map(|d| s(&dir.join(d)).to_string()));
    args.extend(["--out".into(), s(&dir.join(out)).into(), "--json".into()]);
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    vfaug(&a)
}

fn sha(v: &serde_json::Value) -> String {
    let s = v["sha256"]
        .as_str()
        .expect("sha256 in the JSON")
        .to_string();
    assert_eq!(s.len(), 64, "a real sha256: {s:?}");
    s
}

#[test]
fn three_shards_merge_into_the_unsharded_file_and_bad_sets_are_refused() {
    let dir = TempDir::new("shards");
    std::fs::write(dir.join("small.toml"), SMALL).expect("config");
    let full = generate(&dir, "full", &["--workers", "2"]);
    // Each shard on a different executor: the slice does not depend on who computes it.
    let execs: [&[&str]; 3] = [&["--in-process"], &["--workers", "1"], &["--workers", "2"]];
    let mut planned = 0;
    let mut next = 0;
    for (i, ex) in execs.iter().enumerate() {
        let idx = i.to_string();
        let mut a = vec!["--shard-index", &idx, "--shard-count", "3"];
        a.extend_from_slice(ex);
        let j = generate(&dir, &format!("s{i}"), &a);
        assert_eq!(j["shard_index"], i as u64);
        assert_eq!(j["shard_source"], "--shard-index/--shard-count");
        let last = &j["phases"][1];
        assert_eq!(last["phase"], "rollouts");
        assert_eq!(last["items"][0], next, "contiguous slices");
        next = last["items"][1].as_u64().expect("end");
        planned = last["planned_items"].as_u64().expect("planned");
        // Every shard computes the demonstrations its rollouts need, the same ones.
        assert_eq!(j["phases"][0]["kept"], 6);
    }
    assert_eq!(next, planned);
    let m = merge(&dir, &["s2", "s0", "s1"], "merged");
    assert!(m.status.success(), "{}", stderr(&m));
    let mj = last_json(&m);
    assert_eq!(sha(&mj), sha(&full));
    assert_eq!(
        std::fs::read(dir.join("merged/dataset.mcap")).expect("merged"),
        std::fs::read(dir.join("full/dataset.mcap")).expect("full"),
        "byte for byte"
    );
    assert_eq!(mj["trajectories"], full["trajectories"]);
    assert_eq!(
        mj["rollouts"]["rollouts_attempted"],
        full["rollouts"]["rollouts_attempted"]
    );
    assert_eq!(mj["items_computed_by_merge"], 0);
    for d in ["s0", "merged", "merged/dataset.mcap"] {
        let v = vfaug(&["verify", s(&dir.join(d)), "--json"]);
        assert!(v.status.success(), "verify {d}: {}", stderr(&v));
        assert_eq!(last_json(&v)["ok"], true);
    }

    // A missing shard: named, with the items it should have held.
    let e = merge(&dir, &["s0", "s2"], "bad1");
    assert!(!e.status.success());
    let msg = stderr(&e);
    assert!(msg.contains("missing shard 1"), "{msg}");
    assert!(!dir.join("bad1/dataset.mcap").exists());
    // A duplicated shard (a copy under another name).
    copy_dir(&dir.join("s1"), &dir.join("s1copy"));
    let e = merge(&dir, &["s0", "s1", "s1copy", "s2"], "bad2");
    assert!(!e.status.success());
    assert!(
        stderr(&e).contains("shard 1 of 3 given twice"),
        "{}",
        stderr(&e)
    );
    // A shard of another configuration (one more rollout).
    std::fs::write(
        dir.join("other.toml"),
        "[dataset]\ndemos = 6\nrollouts = 11\nrnd_demos = 5\n",
    )
    .expect("config");
    let o = vfaug(&[
        "generate",
        "--config",
        s(&dir.join("other.toml")),
        "--seed",
        "5",
        "--shard-index",
        "1",
        "--shard-count",
        "3",
        "--in-process",
        "--out",
        s(&dir.join("s1other")),
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = merge(&dir, &["s0", "s1other", "s2"], "bad3");
    assert!(!e.status.success());
    let msg = stderr(&e);
    assert!(
        msg.contains("shards of different runs") && msg.contains("config sha256"),
        "{msg}"
    );
    // The output exists now: no clobbering without --force.
    let e = merge(&dir, &["s0", "s1", "s2"], "merged");
    assert!(!e.status.success());
    assert!(stderr(&e).contains("--force"), "{}", stderr(&e));

    // A damaged part: verify and merge both name the file.
    let part = dir.join("s2/rollouts.vfe");
    let mut bytes = std::fs::read(&part).expect("part");
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(&part, bytes).expect("damage");
    let v = vfaug(&["verify", s(&dir.join("s2"))]);
    assert!(!v.status.success());
    assert!(stderr(&v).contains("rollouts.vfe"), "{}", stderr(&v));
    let e = merge(&dir, &["s0", "s1", "s2"], "bad4");
    assert!(!e.status.success());
    assert!(stderr(&e).contains("rollouts.vfe"), "{}", stderr(&e));
}

#[test]
fn one_shard_and_many_shards_and_the_slurm_environment_give_the_same_file() {
    let dir = TempDir::new("shards-n");
    std::fs::write(dir.join("small.toml"), SMALL).expect("config");
    let full = generate(&dir, "full", &["--in-process", "--variant", "rnd"]);
    // N = 1.
    generate(
        &dir,
        "one",
        &[
            "--in-process",
            "--variant",
            "rnd",
            "--shard-index",
            "0",
            "--shard-count",
            "1",
        ],
    );
    let m = merge(&dir, &["one"], "m1");
    assert!(m.status.success(), "{}", stderr(&m));
    assert_eq!(sha(&last_json(&m)), sha(&full));
    // N = 7 from a Slurm array whose ids start at 10 (SLURM_ARRAY_TASK_MIN); the rnd variant's
    // only phase, the demonstrations, is the sliced one.
    let mut names = Vec::new();
    for id in 10..17 {
        let out = dir.join(&format!("t{id}"));
        let o = Command::new(bin("vfaug"))
            .args([
                "generate",
                "--config",
                s(&dir.join("small.toml")),
                "--seed",
                "5",
                "--variant",
                "rnd",
                "--in-process",
                "--out",
                s(&out),
                "--json",
                "-q",
            ])
            .env("SLURM_ARRAY_TASK_ID", id.to_string())
            .env("SLURM_ARRAY_TASK_MIN", "10")
            .env("SLURM_ARRAY_TASK_MAX", "16")
            .env("SLURM_ARRAY_TASK_COUNT", "7")
            .output()
            .expect("spawn");
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(
            stderr(&o).contains("Slurm job array"),
            "logs its source: {}",
            stderr(&o)
        );
        assert_eq!(last_json(&o)["shard_index"], id - 10);
        names.push(format!("t{id}"));
    }
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let m = merge(&dir, &refs, "m7");
    assert!(m.status.success(), "{}", stderr(&m));
    assert_eq!(sha(&last_json(&m)), sha(&full));
    // Flags that contradict the scheduler's environment are refused.
    let o = Command::new(bin("vfaug"))
        .args(["generate", "--shard-index", "0", "--shard-count", "2"])
        .args(["--out", s(&dir.join("x")), "--in-process", "-q"])
        .env("JOB_COMPLETION_INDEX", "1")
        .env("VFAUG_SHARD_COUNT", "2")
        .output()
        .expect("spawn");
    assert!(!o.status.success());
    assert!(stderr(&o).contains("contradicts"), "{}", stderr(&o));
}

#[test]
fn merge_computes_what_shards_of_a_low_acceptance_run_lack() {
    // Rollouts capped at 40 control steps keep only ~30 %: the 20 planned items hold too few
    // successes for 10 kept, so the merge computes the rest, and the file is still the same.
    let dir = TempDir::new("shards-low");
    std::fs::write(
        dir.join("small.toml"),
        "[dataset]\ndemos = 6\nrollouts = 10\n[field]\nmax_steps = 40\n",
    )
    .expect("config");
    let full = generate(&dir, "full", &["--in-process"]);
    let attempted = full["rollouts"]["rollouts_attempted"].as_u64().expect("n");
    for i in ["0", "1"] {
        generate(
            &dir,
            &format!("s{i}"),
            &["--in-process", "--shard-index", i, "--shard-count", "2"],
        );
    }
    let m = merge(&dir, &["s0", "s1"], "merged");
    assert!(m.status.success(), "{}", stderr(&m));
    let mj = last_json(&m);
    assert_eq!(sha(&mj), sha(&full));
    let computed = mj["items_computed_by_merge"].as_u64().expect("computed");
    assert!(computed > 0 && attempted > 19, "{mj}");
    assert_eq!(mj["rollouts"]["rollouts_attempted"], attempted);
}
