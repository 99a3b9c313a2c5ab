//! `vfaug generate`, `augment` and `plot trajectories` end to end on a small configuration.

use vfaug_tests::{TempDir, generate_json, last_json, stderr, vfaug, write_config};

/// A small dataset so the test stays quick: 6 demos + 10 rollouts.
const SMALL: &str = "[dataset]\ndemos = 6\nrollouts = 10\nrnd_demos = 5\n";

fn generate(dir: &TempDir, name: &str, extra: &[&str]) -> serde_json::Value {
    generate_seeded(dir, name, "11", extra)
}

fn generate_seeded(dir: &TempDir, name: &str, seed: &str, extra: &[&str]) -> serde_json::Value {
    let cfg = write_config(dir, "small.toml", SMALL);
    generate_json(&cfg, &dir.join(name), seed, extra)
}

#[test]
fn generate_is_byte_identical_for_the_same_seed() {
    let dir = TempDir::new("generate");
    let a = generate(&dir, "a", &[]);
    let b = generate(&dir, "b", &[]);
    assert_eq!(a["trajectories"], 16);
    assert_eq!(a["by_source"]["demo"], 6);
    assert_eq!(a["by_source"]["field"], 10);
    assert!(a["transitions"].as_u64().expect("transitions") > 16 * 50);
    assert!(a["seconds"].as_f64().expect("seconds") > 0.0);
    assert_eq!(a["sha256"], b["sha256"]);
    let fa = std::fs::read(dir.join("a/dataset.mcap")).expect("a");
    assert_eq!(fa, std::fs::read(dir.join("b/dataset.mcap")).expect("b"));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("a/summary.json")).expect("summary"))
            .expect("summary is JSON");
    assert_eq!(summary["sha256"], a["sha256"]);
    // Another seed, another dataset.
    let c = generate_seeded(&dir, "c", "12", &[]);
    assert_ne!(a["sha256"], c["sha256"]);
}

#[test]
fn generate_variants_have_their_sources() {
    let dir = TempDir::new("variants");
    let wo = generate(&dir, "wo", &["--variant", "wo-aug"]);
    assert_eq!(wo["trajectories"], 6);
    assert_eq!(wo["by_source"]["field"], 0);
    let rnd = generate(&dir, "rnd", &["--variant", "rnd"]);
    assert_eq!(rnd["trajectories"], 5);
    assert_eq!(rnd["by_source"]["rnd"], 5);
}

#[test]
fn augment_adds_rollouts_to_a_demo_file_and_plot_draws_them() {
    let dir = TempDir::new("augment");
    let demos = demo_file(&dir, 4);
    let out = dir.join("aug.mcap");
    let a = vfaug(&[
        "augment",
        "--demos",
        demos.to_str().expect("utf-8"),
        "--per-demo",
        "3",
        "--out",
        out.to_str().expect("utf-8"),
        "--json",
        "-q",
    ]);
    assert!(a.status.success(), "{}", stderr(&a));
    let j = last_json(&a);
    assert_eq!(j["rollouts_attempted"], 12);
    let kept = j["rollouts_kept"].as_u64().expect("kept");
    assert!(kept >= 11, "{j}");
    assert_eq!(j["trajectories"].as_u64().expect("n"), 4 + kept);
    let png = dir.join("fig1.png");
    let p = vfaug(&[
        "plot",
        "trajectories",
        "--dataset",
        out.to_str().expect("utf-8"),
        "--out",
        png.to_str().expect("utf-8"),
    ]);
    assert!(p.status.success(), "{}", stderr(&p));
    let bytes = std::fs::read(&png).expect("png");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(
        bytes.len() > 20_000,
        "a figure with content: {} bytes",
        bytes.len()
    );
}

#[test]
fn augment_rejects_bad_input() {
    let dir = TempDir::new("augment-bad");
    let bogus = dir.join("bogus.bin");
    std::fs::write(
        &bogus,
        b"not a demo file, just some bytes to fill the header",
    )
    .expect("w");
    let o = vfaug(&[
        "augment",
        "--demos",
        bogus.to_str().expect("utf-8"),
        "--total",
        "3",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("bogus.bin"), "{}", stderr(&o));
    let missing = vfaug(&["augment", "--demos", "/nonexistent/d.bin", "--total", "3"]);
    assert!(!missing.status.success());
    assert!(stderr(&missing).contains("/nonexistent/d.bin"));
    let demos = dir.join("demos.bin");
    let d = vfaug(&[
        "demos",
        "--count",
        "1",
        "--out",
        demos.to_str().expect("utf-8"),
        "-q",
    ]);
    assert!(d.status.success());
    let both = vfaug(&[
        "augment",
        "--demos",
        demos.to_str().expect("utf-8"),
        "--total",
        "3",
        "--per-demo",
        "2",
    ]);
    assert!(!both.status.success());
    assert!(stderr(&both).contains("exactly one"), "{}", stderr(&both));
}

#[test]
fn inspect_validates_a_dataset_and_rejects_a_corrupted_one() {
    let dir = TempDir::new("inspect");
    let j = generate(&dir, "g", &[]);
    let f = dir.join("g/dataset.mcap");
    let o = vfaug(&["inspect", f.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let i = last_json(&o);
    assert_eq!(i["valid"], true);
    assert_eq!(i["episodes"], j["trajectories"]);
    assert_eq!(i["transitions"], j["transitions"]);
    assert_eq!(i["by_source"]["field"], 10);
    // A flipped byte in a chunk, and a truncated file: non-zero exit naming the file.
    let mut bytes = std::fs::read(&f).expect("read");
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    let bad = dir.join("bad.mcap");
    std::fs::write(&bad, &bytes).expect("write");
    let o = vfaug(&["inspect", bad.to_str().expect("utf-8")]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("bad.mcap"), "{}", stderr(&o));
    let short = dir.join("short.mcap");
    std::fs::write(&short, &bytes[..1000]).expect("write");
    let o = vfaug(&["inspect", short.to_str().expect("utf-8")]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("short.mcap"), "{}", stderr(&o));
    // A valid MCAP file from a newer schema version: rejected, saying so.
    let newer = dir.join("newer.mcap");
    rewrite_with_version(&f, &newer, "99");
    let o = vfaug(&["inspect", newer.to_str().expect("utf-8")]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("newer.mcap") && e.contains("dataset version 99 is newer"),
        "{e}"
    );
    // The same rewrite with the current version passes: only the version was at fault.
    let same = dir.join("same.mcap");
    rewrite_with_version(&f, &same, i["dataset_version"].as_str().expect("v"));
    let o = vfaug(&["inspect", same.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Copies every message of `src` into a new MCAP file with the metadata's `dataset_version` set
/// to `version` (what a newer vfaug would write).
fn rewrite_with_version(src: &std::path::Path, dst: &std::path::Path, version: &str) {
    let buf = std::fs::read(src).expect("read");
    let summary = mcap::Summary::read(&buf)
        .expect("summary")
        .expect("has one");
    let mut meta = None;
    for idx in &summary.metadata_indexes {
        let m = mcap::read::metadata(&buf, idx).expect("metadata");
        if m.name == "vfaug" {
            meta = Some(m);
        }
    }
    let mut meta = meta.expect("vfaug metadata");
    meta.metadata
        .insert("dataset_version".into(), version.to_string());
    let file = std::io::BufWriter::new(std::fs::File::create(dst).expect("create"));
    let mut w = mcap::Writer::new(file).expect("writer");
    for m in mcap::MessageStream::new(&buf).expect("stream") {
        w.write(&m.expect("message")).expect("write");
    }
    w.write_metadata(&meta).expect("metadata");
    w.finish().expect("finish");
}

/// `dir/demos.bin` with `n` planned demonstrations (`vfaug demos`).
fn demo_file(dir: &TempDir, n: u32) -> std::path::PathBuf {
    let demos = dir.join("demos.bin");
    let count = n.to_string();
    let d = vfaug(&[
        "demos",
        "--count",
        &count,
        "--out",
        demos.to_str().expect("utf-8"),
        "-q",
    ]);
    assert!(d.status.success(), "{}", stderr(&d));
    demos
}

/// The episode records of an MCAP dataset in file order: (index, source).
fn episode_records(path: &std::path::Path) -> Vec<(u32, String)> {
    let buf = std::fs::read(path).expect("read");
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&buf).expect("stream") {
        let m = m.expect("message");
        if m.channel.topic != "/vfaug/episode" {
            continue;
        }
        // CDR after the 4-byte encapsulation: u32 index, then the source as a u32-length string.
        let d = &m.data;
        let u32_at = |i: usize| u32::from_le_bytes(d[i..i + 4].try_into().expect("4 bytes"));
        let len = u32_at(8) as usize;
        let source = String::from_utf8(d[12..12 + len - 1].to_vec()).expect("utf-8");
        out.push((u32_at(4), source));
    }
    out
}

/// Regression: `augment`'s demonstrations, read from a file, go into the dataset two per merged
/// rollout (in one burst at the first rollout they left a pool's workers without orders), so
/// the first rollouts come back before the demonstrations are all written and are held back. The
/// file must still hold every demonstration first, then the rollouts in order, and be the same
/// in-process and on 2 workers.
#[test]
fn augment_writes_its_demonstrations_first_while_early_rollouts_wait() {
    let dir = TempDir::new("augment-order");
    let demos = demo_file(&dir, 5);
    let mut files = Vec::new();
    for (name, placement) in [("in.mcap", "--in-process"), ("pool.mcap", "--workers=2")] {
        let out = dir.join(name);
        let a = vfaug(&[
            "augment",
            "--demos",
            demos.to_str().expect("utf-8"),
            "--per-demo",
            "2",
            placement,
            "--out",
            out.to_str().expect("utf-8"),
            "--json",
            "-q",
        ]);
        assert!(a.status.success(), "{}", stderr(&a));
        let kept = last_json(&a)["rollouts_kept"].as_u64().expect("kept") as usize;
        let eps = episode_records(&out);
        assert_eq!(eps.len(), 5 + kept, "{eps:?}");
        for (i, (index, source)) in eps.iter().enumerate() {
            assert_eq!(*index as usize, i, "{eps:?}");
            let want = if i < 5 { "demo" } else { "field" };
            assert_eq!(source, want, "episode {i} of {name}: {eps:?}");
        }
        files.push(std::fs::read(&out).expect("read"));
    }
    assert!(files[0] == files[1], "in-process and pool datasets differ");
}
