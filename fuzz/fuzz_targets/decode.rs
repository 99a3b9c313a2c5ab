//! Every decoder of `vfaug_protocol::wire` on attacker-controlled bytes: a selector byte, a
//! result or order header, the payload. The checks live in `vfaug_protocol::fuzz` (shared with
//! the corpus replay test `protocol/tests/fuzz_corpus.rs`); see `docs/fuzzing.md`.

#![no_main]

use libfuzzer_sys::fuzz_target;
use vfaug_protocol::fuzz::{TrackingAlloc, fuzz_decode};

// Counts allocations, so a decoder that allocates more than its payload justifies fails.
#[global_allocator]
static ALLOC: TrackingAlloc = TrackingAlloc;

fuzz_target!(|data: &[u8]| fuzz_decode(data));
