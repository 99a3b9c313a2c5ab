//! Replays the committed corpus of the `decode` fuzz target (`fuzz/corpus/decode/`) through the
//! same checks as the target ([`vfaug_protocol::fuzz::fuzz_decode`]), so every input the fuzzer
//! kept stays a regression test without a fuzzer. `docs/fuzzing.md`.
//!
//! The seed files are written by the ignored test `write_seed_corpus`:
//! `cargo test -p vfaug-protocol --test fuzz_corpus -- --ignored write_seed_corpus`.

use std::path::{Path, PathBuf};
use vfaug_protocol::fuzz::{self, Outcome, TrackingAlloc};

// Counts allocations so the decoders' allocation bound is checked here too.
#[global_allocator]
static ALLOC: TrackingAlloc = TrackingAlloc;

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/decode")
}

#[test]
fn corpus_replays_clean() {
    assert!(fuzz::allocation_tracking(), "TrackingAlloc is not counting");
    let dir = corpus_dir();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("corpus entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no corpus files in {}", dir.display());

    let mut failed = Vec::new();
    let mut decoded = 0;
    for p in &files {
        let data = std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        match std::panic::catch_unwind(|| fuzz::fuzz_decode_outcome(&data)) {
            Ok(Outcome::Decoded) => decoded += 1,
            Ok(_) => {}
            Err(_) => failed.push(p.display().to_string()),
        }
    }
    assert!(failed.is_empty(), "corpus inputs that fail: {failed:?}");
    assert!(decoded > 0, "no corpus input decodes a payload");
}

#[test]
fn seeds_are_valid_messages() {
    for (name, data) in fuzz::seed_corpus() {
        let want = if name.starts_with("result-item") || name.starts_with("order-rollouts") {
            Outcome::Decoded
        } else {
            Outcome::Accepted
        };
        assert_eq!(fuzz::fuzz_decode_outcome(&data), want, "seed {name}");
    }
}

#[test]
#[ignore = "writes the seed corpus into fuzz/corpus/decode/"]
fn write_seed_corpus() {
    let dir = corpus_dir();
    std::fs::create_dir_all(&dir).expect("corpus directory");
    for (name, data) in fuzz::seed_corpus() {
        let p = dir.join(format!("seed-{name}"));
        std::fs::write(&p, data).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    }
}
