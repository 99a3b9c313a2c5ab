//! Arbitrary bytes decoded as pool messages, with the invariants every decoder of [`crate::wire`]
//! must keep. This is the body of the `decode` cargo-fuzz target (`fuzz/`) and of the corpus
//! replay test (`protocol/tests/fuzz_corpus.rs`), so a corpus file is checked the same way by
//! both; see `docs/fuzzing.md`.
//!
//! An input is a selector byte (bit 0 clear: a result, set: an order), then
//! `size_of::<ResultHeader>()` or `size_of::<OrderHeader>()` bytes read as the header (native
//! byte order, as in shared memory), then the payload. Each input is checked with every limit of
//! [`MAX_STEPS`]:
//!
//! - a header always fails against another run id (a version error or that run error), and a
//!   shard order against another configuration hash;
//! - an accepted header has a known kind and meets what its consumers rely on: status, source
//!   and steps in range and finite initial state for an ITEM; for a shard, 1 to 2^20 items whose
//!   range `first_index..first_index + count` fits in a `u64`; for rollouts
//!   `1 <= n_refs <= n_demos <= 2^20`, `beta` in [0, 1]; for evaluations a known controller,
//!   trigger code and perturbation;
//! - [`wire::decode_item`] accepts exactly the payloads that hold `steps` rows of finite floats,
//!   yields `h.steps` observation and action rows equal to those floats and the header's id, and
//!   re-encoding with [`wire::write_item_payload`] gives back the payload's bytes and decodes to
//!   the same episode;
//! - [`wire::decode_refs`] yields exactly `n_refs` references, each with an index below
//!   `n_demos`, 1 to `max_steps` steps of finite floats, and the learner's path iff
//!   `model_len > 0`; re-encoding with [`wire::write_refs_and`] gives back the payload's prefix
//!   and decodes to the same references;
//! - nothing panics, and no call allocates more than [`ALLOC_FACTOR`] times its payload plus
//!   [`ALLOC_SLACK`] bytes in total (measured when [`TrackingAlloc`] is the global allocator): a
//!   header count alone never sizes an allocation.

use crate::episodes::{Episode, FailReason, Source};
use crate::wire::{
    self, MAX_PATH_BYTES, MAX_TRIGGER_CODE, OrderHeader, ResultHeader, WIRE_VERSION, WireError,
    order_kind, result_kind,
};
use core::mem::{MaybeUninit, offset_of, size_of};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The step limits (`max_steps`) every input is checked with.
pub const MAX_STEPS: [usize; 3] = [1, 200, 4096];

/// A decoder call may allocate this many times its payload length ...
pub const ALLOC_FACTOR: usize = 4;

/// ... plus this many bytes (error messages).
pub const ALLOC_SLACK: usize = 4096;

/// Largest shard an order may carry (`check_order_header`).
const MAX_SHARD: u64 = 1 << 20;

/// What an input came to (under the largest limit of [`MAX_STEPS`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Shorter than the selector and a header.
    TooShort,
    /// The header was rejected.
    Rejected,
    /// The header was accepted and its kind has no payload to decode.
    Accepted,
    /// The header was accepted and the payload rejected.
    PayloadRejected,
    /// The header was accepted and the payload decoded.
    Decoded,
}

/// Decodes `data` as a message and panics if any invariant of the module doc is broken.
pub fn fuzz_decode(data: &[u8]) {
    let _ = fuzz_decode_outcome(data);
}

/// [`fuzz_decode`], also telling what the input came to.
pub fn fuzz_decode_outcome(data: &[u8]) -> Outcome {
    let Some((&selector, rest)) = data.split_first() else {
        return Outcome::TooShort;
    };
    let mut outcome = Outcome::TooShort;
    if selector & 1 == 0 {
        let Some((h, payload)) = read_result_header(rest) else {
            return Outcome::TooShort;
        };
        for max_steps in MAX_STEPS {
            outcome = check_result(&h, payload, max_steps);
        }
    } else {
        let Some((h, payload)) = read_order_header(rest) else {
            return Outcome::TooShort;
        };
        for max_steps in MAX_STEPS {
            outcome = check_order(&h, payload, max_steps);
        }
    }
    outcome
}

fn read_result_header(b: &[u8]) -> Option<(ResultHeader, &[u8])> {
    if b.len() < size_of::<ResultHeader>() {
        return None;
    }
    // SAFETY: `ResultHeader` is `#[repr(C)]` and holds only u32, u64, f32 and arrays of f32, so
    // every bit pattern of its size is a valid value; `b` holds at least that many initialised
    // bytes, and `read_unaligned` does not need `b` to be aligned.
    let h = unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<ResultHeader>()) };
    Some((h, &b[size_of::<ResultHeader>()..]))
}

fn read_order_header(b: &[u8]) -> Option<(OrderHeader, &[u8])> {
    if b.len() < size_of::<OrderHeader>() {
        return None;
    }
    // SAFETY: as in `read_result_header`: `OrderHeader` is `#[repr(C)]` of u32, u64 and f32 only.
    let h = unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<OrderHeader>()) };
    Some((h, &b[size_of::<OrderHeader>()..]))
}

/// A rejection against run `wrong` of a message of run `run_id` with `version`.
fn assert_wrong_run(got: Result<(), WireError>, version: u32, run_id: u64, wrong: u64) {
    match got {
        Err(WireError::Version { got }) => {
            assert!(
                got == version && version != WIRE_VERSION,
                "version error for {version}"
            )
        }
        Err(WireError::Run { got, expected }) => assert!(
            version == WIRE_VERSION && got == run_id && expected == wrong,
            "run error {got:#x}/{expected:#x} for run {run_id:#x} checked as {wrong:#x}"
        ),
        other => panic!("a message of run {run_id:#x} checked as run {wrong:#x}: {other:?}"),
    }
}

fn check_result(h: &ResultHeader, payload: &[u8], max_steps: usize) -> Outcome {
    let wrong = h.run_id ^ 1;
    let got = measured(0, || wire::check_result_header(h, wrong, max_steps));
    assert_wrong_run(got, h.version, h.run_id, wrong);
    if measured(0, || wire::check_result_header(h, h.run_id, max_steps)).is_err() {
        return Outcome::Rejected;
    }
    assert_eq!(h.version, WIRE_VERSION);
    match h.kind {
        result_kind::READY | result_kind::DONE => return Outcome::Accepted,
        result_kind::ITEM => {}
        k => panic!("result kind {k} accepted"),
    }
    assert!(h.status <= 2, "status {} accepted", h.status);
    assert!(h.source <= 2, "source {} accepted", h.source);
    assert!(h.steps as usize <= max_steps, "{} steps accepted", h.steps);
    assert!(
        h.init.iter().chain(&h.distance).all(|v| v.is_finite()),
        "non-finite header accepted"
    );

    let steps = h.steps as usize;
    let need = wire::item_payload_len(steps);
    let valid = h.status != 0 || payload.len() >= need && all_finite(&payload[..need]);
    let (id, outcome) = match measured(payload.len(), || wire::decode_item(h, payload)) {
        Ok(v) => {
            assert!(
                valid,
                "an invalid payload of {} bytes decoded",
                payload.len()
            );
            v
        }
        Err(e) => {
            assert!(!valid, "a valid payload rejected: {e}");
            return Outcome::PayloadRejected;
        }
    };
    let source = match h.source {
        0 => Source::Demo,
        1 => Source::Field,
        _ => Source::Rnd,
    };
    assert_eq!((id.source, id.demo_id, id.k), (source, h.demo_id, h.k));
    let ep = match (h.status, outcome) {
        (1, Err(FailReason::Plan)) | (2, Err(FailReason::Execution)) => return Outcome::Decoded,
        (0, Ok(ep)) => ep,
        (s, o) => panic!("status {s} decoded as {o:?}"),
    };
    assert_eq!(ep.id, id);
    // The success bit, not the status, says whether a kept episode succeeded (on-policy
    // episodes are kept either way).
    assert_eq!(ep.success, h.eval_flags & wire::SUCCESS_FLAG != 0);
    assert_eq!(bits(&ep.init), bits(&h.init));
    assert_eq!(ep.obs.len(), steps, "observation rows");
    assert_eq!(ep.actions.len(), steps, "action rows");
    assert_finite(&ep);

    // The payload's bytes are the episode's floats: re-encoding gives them back exactly.
    let bytes = encoded(need, |b| wire::write_item_payload(b, &ep));
    assert_eq!(bytes, payload[..need], "re-encoded item");
    match wire::decode_item(h, &bytes) {
        Ok((again_id, Ok(again))) => {
            assert_eq!(again_id, id);
            assert_same(&again, &ep);
        }
        other => panic!("a re-encoded item did not decode: {other:?}"),
    }
    Outcome::Decoded
}

fn check_order(h: &OrderHeader, payload: &[u8], max_steps: usize) -> Outcome {
    let wrong = h.run_id ^ 1;
    let got = measured(0, || wire::check_order_header(h, wrong, h.config_hash));
    assert_wrong_run(got, h.version, h.run_id, wrong);
    let shard = matches!(
        h.kind,
        order_kind::DEMOS | order_kind::ROLLOUTS | order_kind::EVAL
    );
    if shard && h.version == WIRE_VERSION {
        let other = h.config_hash ^ 1;
        let got = measured(0, || wire::check_order_header(h, h.run_id, other));
        assert!(
            matches!(got, Err(WireError::Malformed(_))),
            "a shard order accepted under another configuration: {got:?}"
        );
    }
    if measured(0, || wire::check_order_header(h, h.run_id, h.config_hash)).is_err() {
        return Outcome::Rejected;
    }
    assert_eq!(h.version, WIRE_VERSION);
    match h.kind {
        order_kind::GO | order_kind::SHUTDOWN => return Outcome::Accepted,
        order_kind::DEMOS | order_kind::ROLLOUTS | order_kind::EVAL => {}
        k => panic!("order kind {k} accepted"),
    }
    assert!(
        (1..=MAX_SHARD).contains(&h.count),
        "shard of {} accepted",
        h.count
    );
    assert!(
        h.first_index.checked_add(h.count).is_some(),
        "shard {}..{}+{} accepted: its item range overflows",
        h.first_index,
        h.first_index,
        h.count
    );
    if h.kind == order_kind::DEMOS {
        return Outcome::Accepted;
    }
    if h.kind == order_kind::EVAL {
        assert!(h.controller <= 2, "controller {} accepted", h.controller);
        assert!(
            h.n_refs <= MAX_PATH_BYTES,
            "{}-byte path accepted",
            h.n_refs
        );
        assert!(
            h.eval_step <= MAX_TRIGGER_CODE,
            "trigger {} accepted",
            h.eval_step
        );
        assert!(h.eval_radius.is_finite() && h.eval_radius <= 1.0);
        assert!(h.eval_push.is_finite() && (0.0..=1.0).contains(&h.eval_push));
        return Outcome::Accepted;
    }
    assert!(
        1 <= h.n_refs && h.n_refs <= h.n_demos && u64::from(h.n_demos) <= MAX_SHARD,
        "{} references of {} demonstrations accepted",
        h.n_refs,
        h.n_demos
    );
    assert!(h.model_len <= MAX_PATH_BYTES);
    assert!(h.beta.is_finite() && (0.0..=1.0).contains(&h.beta));

    let Ok((refs, model)) = measured(payload.len(), || wire::decode_refs(h, payload, max_steps))
    else {
        return Outcome::PayloadRejected;
    };
    assert_eq!(refs.len(), h.n_refs as usize, "references decoded");
    for (index, ep) in &refs {
        assert!(
            *index < h.n_demos,
            "reference {index} of {} demonstrations",
            h.n_demos
        );
        assert!(
            (1..=max_steps).contains(&ep.actions.len()),
            "reference steps"
        );
        assert_eq!(ep.obs.len(), ep.actions.len(), "reference rows");
        assert_eq!((ep.id.source, ep.id.k), (Source::Demo, 0));
        assert!(ep.success);
        assert_finite(ep);
    }
    match &model {
        Some(p) => assert_eq!(p.len(), h.model_len as usize, "learner path"),
        None => assert_eq!(h.model_len, 0, "learner path missing"),
    }

    // Re-encoding gives back the payload's prefix exactly, and that decodes to the same.
    let view: Vec<(u32, &Episode)> = refs.iter().map(|(i, ep)| (*i, ep)).collect();
    let tail = model.as_deref().unwrap_or("").as_bytes();
    let len = refs.iter().map(|(_, ep)| wire::ref_len(ep)).sum::<usize>() + tail.len();
    let bytes = encoded(len, |b| {
        assert_eq!(wire::write_refs_and(b, &view, tail), len, "bytes written")
    });
    assert_eq!(bytes, payload[..len], "re-encoded references");
    match wire::decode_refs(h, &bytes, max_steps) {
        Ok((again, again_model)) => {
            assert_eq!(again_model, model);
            assert_eq!(again.len(), refs.len());
            for ((i, a), (j, b)) in again.iter().zip(&refs) {
                assert_eq!(i, j);
                assert_same(a, b);
            }
        }
        Err(e) => panic!("re-encoded references did not decode: {e}"),
    }
    Outcome::Decoded
}

fn all_finite(b: &[u8]) -> bool {
    b.chunks_exact(4)
        .all(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]).is_finite())
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn assert_finite(ep: &Episode) {
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    assert!(finite(&ep.init), "non-finite initial state");
    assert!(ep.obs.iter().all(|o| finite(o)), "non-finite observation");
    assert!(ep.actions.iter().all(|a| finite(a)), "non-finite action");
}

/// Equal bit for bit (`PartialEq` on floats would take -0 for 0).
fn assert_same(a: &Episode, b: &Episode) {
    assert_eq!((a.id, a.success), (b.id, b.success));
    assert_eq!(bits(&a.init), bits(&b.init));
    assert_eq!(a.obs.len(), b.obs.len());
    assert_eq!(a.actions.len(), b.actions.len());
    for (x, y) in a.obs.iter().zip(&b.obs) {
        assert_eq!(bits(x), bits(y));
    }
    for (x, y) in a.actions.iter().zip(&b.actions) {
        assert_eq!(bits(x), bits(y));
    }
}

/// The bytes an in-place encoder writes into a `len`-byte buffer.
fn encoded(len: usize, write: impl FnOnce(&mut [MaybeUninit<u8>])) -> Vec<u8> {
    let mut buf = vec![MaybeUninit::new(0u8); len];
    write(&mut buf);
    // SAFETY: every byte was initialised (to 0) when the buffer was made, and the encoders only
    // ever write initialised values into it.
    buf.iter().map(|b| unsafe { b.assume_init() }).collect()
}

thread_local! {
    /// Bytes this thread has asked [`TrackingAlloc`] for (wrapping).
    static ALLOCATED: Cell<usize> = const { Cell::new(0) };
}

fn allocated() -> usize {
    ALLOCATED.try_with(Cell::get).unwrap_or(0)
}

fn count(bytes: usize) {
    let _ = ALLOCATED.try_with(|c| c.set(c.get().wrapping_add(bytes)));
}

/// Runs `f` and asserts it allocated at most `ALLOC_FACTOR * payload_len + ALLOC_SLACK` bytes.
fn measured<T>(payload_len: usize, f: impl FnOnce() -> T) -> T {
    let before = allocated();
    let out = f();
    let used = allocated().wrapping_sub(before);
    let allowed = ALLOC_FACTOR * payload_len + ALLOC_SLACK;
    assert!(
        used <= allowed,
        "a decoder allocated {used} bytes for a {payload_len}-byte payload (allowed {allowed})"
    );
    out
}

/// The system allocator, counting the bytes each thread asks for, so [`fuzz_decode`] can bound
/// what the decoders allocate. Install it with `#[global_allocator]` in the fuzz target and the
/// replay test; without it the allocation check passes vacuously.
#[derive(Debug, Clone, Copy, Default)]
pub struct TrackingAlloc;

// SAFETY: every method forwards to `System` with the caller's arguments; the counter is a
// const-initialised thread-local `Cell` without a destructor, which does not allocate.
unsafe impl GlobalAlloc for TrackingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        // SAFETY: the caller's guarantees for `alloc` hold for `System.alloc`.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count(layout.size());
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` through this allocator with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size);
        // SAFETY: as for `dealloc`; `new_size` is the caller's, valid for `layout.align()`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Whether [`TrackingAlloc`] is the global allocator (so the allocation bound is checked).
pub fn allocation_tracking() -> bool {
    let before = allocated();
    let v: Vec<u8> = std::hint::black_box(Vec::with_capacity(64));
    drop(v);
    allocated().wrapping_sub(before) >= 64
}

/// Writes the fields of a value into `buf` at their `#[repr(C)]` offsets (native byte order).
macro_rules! put_fields {
    ($buf:ident, $ty:ty, $($field:ident),+) => {
        $(
            let at = offset_of!($ty, $field);
            let bytes = $field.ne_bytes();
            $buf[at..at + bytes.len()].copy_from_slice(&bytes);
        )+
    };
}

trait NeBytes {
    fn ne_bytes(&self) -> Vec<u8>;
}

impl NeBytes for u32 {
    fn ne_bytes(&self) -> Vec<u8> {
        self.to_ne_bytes().to_vec()
    }
}

impl NeBytes for u64 {
    fn ne_bytes(&self) -> Vec<u8> {
        self.to_ne_bytes().to_vec()
    }
}

impl NeBytes for f32 {
    fn ne_bytes(&self) -> Vec<u8> {
        self.to_ne_bytes().to_vec()
    }
}

impl<const N: usize> NeBytes for [f32; N] {
    fn ne_bytes(&self) -> Vec<u8> {
        self.iter().flat_map(|x| x.to_ne_bytes()).collect()
    }
}

/// A result as a fuzz input: selector 0, the header's bytes (padding zeroed), the payload.
pub fn result_input(h: &ResultHeader, payload: &[u8]) -> Vec<u8> {
    let ResultHeader {
        version,
        kind,
        run_id,
        slot,
        attempt,
        shard,
        seq,
        status,
        index,
        source,
        k,
        demo_id,
        steps,
        plan_us,
        init,
        uniform,
        distance,
        eval_flags,
        eval_phase_steps,
        eval_fired_at,
    } = *h;
    let mut head = vec![0u8; size_of::<ResultHeader>()];
    put_fields!(
        head,
        ResultHeader,
        version,
        kind,
        run_id,
        slot,
        attempt,
        shard,
        seq,
        status,
        index,
        source,
        k,
        demo_id,
        steps,
        plan_us,
        init,
        uniform,
        distance,
        eval_flags,
        eval_phase_steps,
        eval_fired_at
    );
    [&[0u8][..], &head, payload].concat()
}

/// An order as a fuzz input: selector 1, the header's bytes, the payload.
pub fn order_input(h: &OrderHeader, payload: &[u8]) -> Vec<u8> {
    let OrderHeader {
        version,
        kind,
        run_id,
        shard,
        attempt,
        random_start,
        first_index,
        count,
        seed,
        config_hash,
        n_demos,
        n_refs,
        eval_step,
        controller,
        eval_radius,
        eval_push,
        beta,
        model_len,
    } = *h;
    let mut head = vec![0u8; size_of::<OrderHeader>()];
    put_fields!(
        head,
        OrderHeader,
        version,
        kind,
        run_id,
        shard,
        attempt,
        random_start,
        first_index,
        count,
        seed,
        config_hash,
        n_demos,
        n_refs,
        eval_step,
        controller,
        eval_radius,
        eval_push,
        beta,
        model_len
    );
    [&[1u8][..], &head, payload].concat()
}

/// A deterministic episode of `steps` steps with finite, distinct values: the corpus's, and a
/// fixture for tests of the wire's users.
pub fn episode(source: Source, demo_id: u64, k: u32, steps: usize) -> Episode {
    let f = |t: usize, i: usize| (t as f32 * 0.01 + i as f32 * 0.1).sin();
    Episode {
        id: crate::episodes::EpisodeId { source, demo_id, k },
        success: true,
        init: [0.0, 0.1, 0.35, 0.0, 0.08, 0.45, -0.05, 0.3],
        obs: (0..steps)
            .map(|t| std::array::from_fn(|i| f(t, i)))
            .collect(),
        actions: (0..steps)
            .map(|t| std::array::from_fn(|i| -f(t, i)))
            .collect(),
    }
}

/// Valid messages of every kind, encoded with the wire's own encoders, as (name, fuzz input):
/// the seed corpus of the fuzz target. Every one is accepted; ITEM and ROLLOUTS ones decode.
pub fn seed_corpus() -> Vec<(&'static str, Vec<u8>)> {
    const RUN: u64 = 0x5eed_0000_0000_0001;
    const CONFIG: u64 = 0xc0f1_6000_0000_0002;
    let result = |kind| ResultHeader {
        version: WIRE_VERSION,
        kind,
        run_id: RUN,
        slot: 1,
        attempt: 2,
        shard: 3,
        ..Default::default()
    };
    let order = |kind| OrderHeader {
        version: WIRE_VERSION,
        kind,
        run_id: RUN,
        shard: 3,
        attempt: 1,
        config_hash: CONFIG,
        seed: 42,
        ..Default::default()
    };
    let item = |ep: &Episode, status| {
        let steps = if status == 0 { ep.actions.len() } else { 0 };
        let h = ResultHeader {
            status,
            index: 17,
            seq: 4,
            source: ep.id.source as u32,
            k: ep.id.k,
            demo_id: ep.id.demo_id,
            steps: steps as u32,
            init: ep.init,
            distance: [0.01, 0.02, 0.03, 0.04],
            eval_flags: if status == 0 && ep.success {
                wire::SUCCESS_FLAG
            } else {
                0
            },
            ..result(result_kind::ITEM)
        };
        let payload = encoded(wire::item_payload_len(steps), |b| {
            if status == 0 {
                wire::write_item_payload(b, ep)
            }
        });
        result_input(&h, &payload)
    };
    let rollouts = |refs: &[(u32, &Episode)], model: &str, beta| {
        let len = refs.iter().map(|(_, ep)| wire::ref_len(ep)).sum::<usize>() + model.len();
        let payload = encoded(len, |b| {
            wire::write_refs_and(b, refs, model.as_bytes());
        });
        let h = OrderHeader {
            first_index: 8,
            count: 4,
            n_demos: 4,
            n_refs: refs.len() as u32,
            beta,
            model_len: model.len() as u32,
            ..order(order_kind::ROLLOUTS)
        };
        order_input(&h, &payload)
    };

    let field = episode(Source::Field, 2, 5, 3);
    let long = episode(Source::Demo, 6, 0, 201);
    let a = episode(Source::Demo, 0, 0, 3);
    let b = episode(Source::Demo, 2, 0, 2);
    let path = "runs/mlp/checkpoint";
    let eval = OrderHeader {
        count: 2,
        eval_step: 40,
        controller: wire::controller::MODEL,
        eval_radius: 0.05,
        eval_push: 0.02,
        n_refs: path.len() as u32,
        ..order(order_kind::EVAL)
    };
    vec![
        (
            "result-ready",
            result_input(&result(result_kind::READY), &[]),
        ),
        ("result-item", item(&field, 0)),
        ("result-item-201-steps", item(&long, 0)),
        ("result-item-plan-failed", item(&field, 1)),
        (
            "result-done",
            result_input(
                &ResultHeader {
                    index: 4,
                    ..result(result_kind::DONE)
                },
                &[],
            ),
        ),
        ("order-go", order_input(&order(order_kind::GO), &[])),
        (
            "order-demos",
            order_input(
                &OrderHeader {
                    count: 4,
                    random_start: 1,
                    ..order(order_kind::DEMOS)
                },
                &[],
            ),
        ),
        ("order-rollouts", rollouts(&[(0, &a), (2, &b)], "", 0.0)),
        (
            "order-rollouts-on-policy",
            rollouts(&[(0, &a), (2, &b)], path, 0.5),
        ),
        ("order-eval", order_input(&eval, path.as_bytes())),
        (
            "order-shutdown",
            order_input(&order(order_kind::SHUTDOWN), &[]),
        ),
    ]
}
