//! Wire types of the worker pool: what travels over iceoryx2 shared memory between the
//! coordinator and its workers.
//!
//! Every message is a `#[repr(C)]` [`ZeroCopySend`] user header plus a `[u8]` payload written in
//! place into the loaned shared-memory slice: observation and action floats are stored there
//! directly (little-endian), never serialized through an intermediate buffer. Every message read
//! from shared memory is validated before use — version, run id, kind, lengths, ids in range,
//! finite floats — and rejected (counted, never trusted) otherwise.
//!
//! Orders (coordinator → worker): GO after the handshake, a shard of a job (its first item index
//! and count; for rollouts the reference demonstrations it needs), or SHUTDOWN.
//! Results (worker → coordinator): READY, one ITEM message per item of a shard (its episode), and
//! a final DONE(n) per shard. A shard is committed only when DONE arrives with n equal to the
//! items received for that (shard, attempt); anything of a superseded attempt is ignored.

use crate::episodes::{Episode, EpisodeId, FailReason, Source};
use crate::layout::{ACTION_DIM, OBS_DIM};
use iceoryx2::prelude::ZeroCopySend;

/// Version of the wire format; checked on both sides.
pub const WIRE_VERSION: u32 = 3;

/// Order kinds.
pub mod order_kind {
    /// Start working (after READY).
    pub const GO: u32 = 1;
    /// A shard of planned demonstrations.
    pub const DEMOS: u32 = 2;
    /// A shard of velocity-field rollouts.
    pub const ROLLOUTS: u32 = 3;
    /// Exit cleanly.
    pub const SHUTDOWN: u32 = 4;
    /// A shard of evaluation episodes.
    pub const EVAL: u32 = 5;
}

/// Evaluation controllers (`OrderHeader::controller`).
pub mod controller {
    /// A trained policy, MLP or Diffusion Policy (the payload holds its checkpoint directory,
    /// UTF-8; the worker reads the class from the checkpoint).
    pub const MODEL: u32 = 0;
    /// The scripted grasp.
    pub const SCRIPTED: u32 = 1;
    /// The velocity field.
    pub const FIELD: u32 = 2;
}

/// Result kinds.
pub mod result_kind {
    /// The worker's ports are up.
    pub const READY: u32 = 1;
    /// One item of a shard.
    pub const ITEM: u32 = 2;
    /// The shard is complete with `count` items.
    pub const DONE: u32 = 3;
}

/// Header of an order.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("VfaugOrderHeader")]
pub struct OrderHeader {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// One of [`order_kind`].
    pub kind: u32,
    /// The run this order belongs to.
    pub run_id: u64,
    /// Shard number.
    pub shard: u64,
    /// Attempt of this shard (grows with every re-dispatch).
    pub attempt: u32,
    /// For demonstrations: random starts.
    pub random_start: u32,
    /// First item index of the shard.
    pub first_index: u64,
    /// Items in the shard.
    pub count: u64,
    /// Run seed.
    pub seed: u64,
    /// Hash of the configuration the worker must have loaded.
    pub config_hash: u64,
    /// For rollouts: demonstrations in the job (item i uses demonstration i mod n).
    pub n_demos: u32,
    /// For rollouts: demonstration records in the payload; for evaluations: payload bytes.
    pub n_refs: u32,
    /// For evaluations: the re-placement step.
    pub eval_step: u32,
    /// For evaluations: one of [`controller`].
    pub controller: u32,
    /// For evaluations: distance the cube is moved (m); negative: a fresh pose in its area.
    pub eval_radius: f32,
    /// For evaluations: distance the end effector is pushed (m).
    pub eval_push: f32,
    /// For on-policy rollouts: probability of executing the field's action.
    pub beta: f32,
    /// For on-policy rollouts: bytes of the learner's checkpoint path (UTF-8), after the
    /// reference demonstrations; 0 for velocity-field rollouts.
    pub model_len: u32,
}

/// Largest trigger code an evaluation order may carry (steps below 2^20, three events above).
pub const MAX_TRIGGER_CODE: u32 = (1 << 20) + 2;

/// Longest checkpoint path an order may carry (bytes).
pub const MAX_PATH_BYTES: u32 = 4096;

/// Header of a result.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("VfaugResultHeader")]
pub struct ResultHeader {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// One of [`result_kind`].
    pub kind: u32,
    /// The run.
    pub run_id: u64,
    /// The worker slot that sent it.
    pub slot: u32,
    /// Attempt of the shard.
    pub attempt: u32,
    /// Shard number.
    pub shard: u64,
    /// Sequence number within (shard, attempt).
    pub seq: u32,
    /// 0 kept, 1 plan failed, 2 execution failed.
    pub status: u32,
    /// Item index in the job; for DONE, the number of items sent.
    pub index: u64,
    /// Episode source (0 demo, 1 field, 2 rnd).
    pub source: u32,
    /// Rollout k.
    pub k: u32,
    /// Demonstration id.
    pub demo_id: u64,
    /// Control steps in the payload.
    pub steps: u32,
    /// Planning time (µs), demonstrations only; reported, never written to a file.
    pub plan_us: u32,
    /// Initial state.
    pub init: [f32; 8],
    /// Rollouts: 1 when the start was uniform in the workspace.
    pub uniform: u32,
    /// Rollouts: distance to τ at 0, 10, 20, 40 steps.
    pub distance: [f32; 4],
    /// Bit 0 set for an evaluation result, bit 1 perturbed before the grasp (evaluations), bit 2
    /// the episode succeeded (every kept episode: on-policy episodes are kept either way).
    pub eval_flags: u32,
    /// Evaluations: the phase the re-placement landed in; bits 8.. the steps run.
    pub eval_phase_steps: u32,
    /// Evaluations: the control step at which the re-placement happened (`u32::MAX`: never).
    pub eval_fired_at: u32,
}

/// Bytes of one step in a result payload: observation then action floats.
pub const STEP_BYTES: usize = 4 * (OBS_DIM + ACTION_DIM);

/// Why a message was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Another wire version.
    #[error("wire version {got}, expected {WIRE_VERSION}")]
    Version {
        /// The version found.
        got: u32,
    },
    /// Another run (a stale process).
    #[error("message of run {got:#x}, this run is {expected:#x}")]
    Run {
        /// Found.
        got: u64,
        /// Expected.
        expected: u64,
    },
    /// Anything else malformed.
    #[error("malformed message: {0}")]
    Malformed(String),
}

fn bad(s: impl Into<String>) -> WireError {
    WireError::Malformed(s.into())
}

/// Writes little-endian f32s into an uninitialised byte slice, returning the bytes written.
pub fn put_f32s(dst: &mut [core::mem::MaybeUninit<u8>], at: usize, v: &[f32]) -> usize {
    let mut o = at;
    for x in v {
        for b in x.to_le_bytes() {
            dst[o].write(b);
            o += 1;
        }
    }
    o - at
}

fn put_bytes(dst: &mut [core::mem::MaybeUninit<u8>], at: usize, v: &[u8]) -> usize {
    for (i, b) in v.iter().enumerate() {
        dst[at + i].write(*b);
    }
    v.len()
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

type Steps = (Vec<[f32; OBS_DIM]>, Vec<[f32; ACTION_DIM]>);

/// Reads `steps` (observation, action) rows starting at byte `at`; every value must be finite.
/// The caller has checked that the payload is long enough.
fn read_steps(payload: &[u8], at: usize, steps: usize) -> Result<Steps, WireError> {
    let mut obs = Vec::with_capacity(steps);
    let mut actions = Vec::with_capacity(steps);
    for t in 0..steps {
        let base = at + t * STEP_BYTES;
        let mut o = [0.0f32; OBS_DIM];
        let mut a = [0.0f32; ACTION_DIM];
        for (i, v) in o.iter_mut().enumerate() {
            *v = f32_at(payload, base + 4 * i);
        }
        for (i, v) in a.iter_mut().enumerate() {
            *v = f32_at(payload, base + 4 * (OBS_DIM + i));
        }
        if !o.iter().chain(&a).all(|v| v.is_finite()) {
            return Err(bad(format!("non-finite value at step {t}")));
        }
        obs.push(o);
        actions.push(a);
    }
    Ok((obs, actions))
}

/// The bit of [`ResultHeader::eval_flags`] that says the episode succeeded.
pub const SUCCESS_FLAG: u32 = 4;

/// Payload bytes of an item result with `steps` steps.
pub fn item_payload_len(steps: usize) -> usize {
    steps * STEP_BYTES
}

/// Writes an episode's steps into a result payload in place.
pub fn write_item_payload(dst: &mut [core::mem::MaybeUninit<u8>], ep: &Episode) {
    let mut at = 0;
    for (o, a) in ep.obs.iter().zip(&ep.actions) {
        at += put_f32s(dst, at, o);
        at += put_f32s(dst, at, a);
    }
    // A zero-step result still loans one byte; give it a defined value.
    for b in dst.iter_mut().skip(at) {
        b.write(0);
    }
}

/// The version and run id every message carries.
fn check_envelope(version: u32, got: u64, run_id: u64) -> Result<(), WireError> {
    if version != WIRE_VERSION {
        return Err(WireError::Version { got: version });
    }
    if got != run_id {
        return Err(WireError::Run {
            got,
            expected: run_id,
        });
    }
    Ok(())
}

/// Checks a result header against the run and the configured limits.
pub fn check_result_header(
    h: &ResultHeader,
    run_id: u64,
    max_steps: usize,
) -> Result<(), WireError> {
    check_envelope(h.version, h.run_id, run_id)?;
    match h.kind {
        result_kind::READY | result_kind::DONE => Ok(()),
        result_kind::ITEM => {
            if h.status > 2 {
                return Err(bad(format!("status {}", h.status)));
            }
            if h.source > 2 {
                return Err(bad(format!("source {}", h.source)));
            }
            if h.steps as usize > max_steps {
                return Err(bad(format!("{} steps > {max_steps}", h.steps)));
            }
            if h.status == 0 && h.steps == 0 && h.eval_flags & 1 == 0 {
                return Err(bad("a kept episode without steps"));
            }
            if !h.init.iter().all(|v| v.is_finite()) || !h.distance.iter().all(|v| v.is_finite()) {
                return Err(bad("non-finite header value"));
            }
            Ok(())
        }
        k => Err(bad(format!("result kind {k}"))),
    }
}

/// Decodes an ITEM result into (id, outcome) after [`check_result_header`].
pub fn decode_item(
    h: &ResultHeader,
    payload: &[u8],
) -> Result<(EpisodeId, Result<Episode, FailReason>), WireError> {
    let source = match h.source {
        0 => Source::Demo,
        1 => Source::Field,
        _ => Source::Rnd,
    };
    let id = EpisodeId {
        source,
        demo_id: h.demo_id,
        k: h.k,
    };
    match h.status {
        1 => return Ok((id, Err(FailReason::Plan))),
        2 => return Ok((id, Err(FailReason::Execution))),
        _ => {}
    }
    let steps = h.steps as usize;
    let need = item_payload_len(steps);
    if payload.len() < need {
        return Err(bad(format!(
            "payload {} bytes, {steps} steps need {need}",
            payload.len()
        )));
    }
    let (obs, actions) = read_steps(payload, 0, steps)?;
    Ok((
        id,
        Ok(Episode {
            id,
            success: h.eval_flags & SUCCESS_FLAG != 0,
            init: h.init,
            obs,
            actions,
        }),
    ))
}

/// Bytes of one reference demonstration in a rollout order.
pub fn ref_len(ep: &Episode) -> usize {
    8 + 4 + 4 + 32 + ep.actions.len() * STEP_BYTES
}

/// Writes reference demonstrations (with their index in the job) into an order payload.
pub fn write_refs(dst: &mut [core::mem::MaybeUninit<u8>], refs: &[(u32, &Episode)]) -> usize {
    let mut at = 0;
    for (index, ep) in refs {
        at += put_bytes(dst, at, &ep.id.demo_id.to_le_bytes());
        at += put_bytes(dst, at, &index.to_le_bytes());
        at += put_bytes(dst, at, &(ep.actions.len() as u32).to_le_bytes());
        at += put_f32s(dst, at, &ep.init);
        for (o, a) in ep.obs.iter().zip(&ep.actions) {
            at += put_f32s(dst, at, o);
            at += put_f32s(dst, at, a);
        }
    }
    for b in dst.iter_mut().skip(at) {
        b.write(0);
    }
    at
}

/// Checks an order header.
pub fn check_order_header(h: &OrderHeader, run_id: u64, config_hash: u64) -> Result<(), WireError> {
    check_envelope(h.version, h.run_id, run_id)?;
    match h.kind {
        order_kind::GO | order_kind::SHUTDOWN => Ok(()),
        order_kind::DEMOS | order_kind::ROLLOUTS | order_kind::EVAL => {
            if h.config_hash != config_hash {
                return Err(bad(format!(
                    "config hash {:#x}, the worker loaded {config_hash:#x}",
                    h.config_hash
                )));
            }
            // The worker walks first_index..first_index + count: that must not overflow.
            if h.count == 0 || h.count > 1 << 20 || h.first_index.checked_add(h.count).is_none() {
                return Err(bad(format!(
                    "shard of {} items from {}",
                    h.count, h.first_index
                )));
            }
            if h.kind == order_kind::ROLLOUTS && (h.n_demos == 0 || h.n_refs == 0) {
                return Err(bad("rollout shard without demonstrations"));
            }
            if h.kind == order_kind::ROLLOUTS && (h.n_demos > 1 << 20 || h.n_refs > h.n_demos) {
                return Err(bad(format!(
                    "{} references of {} demonstrations",
                    h.n_refs, h.n_demos
                )));
            }
            if h.kind == order_kind::EVAL {
                if h.controller > 2 || h.n_refs > MAX_PATH_BYTES {
                    return Err(bad(format!(
                        "evaluation controller {} with a {}-byte path",
                        h.controller, h.n_refs
                    )));
                }
                if h.eval_step > MAX_TRIGGER_CODE {
                    return Err(bad(format!("trigger code {}", h.eval_step)));
                }
                let radius_ok = h.eval_radius.is_finite() && h.eval_radius <= 1.0;
                let push_ok = h.eval_push.is_finite() && (0.0..=1.0).contains(&h.eval_push);
                if !radius_ok || !push_ok {
                    return Err(bad(format!(
                        "perturbation radius {} / push {}",
                        h.eval_radius, h.eval_push
                    )));
                }
            }
            if h.kind == order_kind::ROLLOUTS
                && (h.model_len > MAX_PATH_BYTES
                    || !h.beta.is_finite()
                    || !(0.0..=1.0).contains(&h.beta))
            {
                return Err(bad(format!(
                    "on-policy learner path of {} bytes, beta {}",
                    h.model_len, h.beta
                )));
            }
            Ok(())
        }
        k => Err(bad(format!("order kind {k}"))),
    }
}

/// The reference demonstrations of a rollout order, (index in the job, episode), and the
/// learner's checkpoint path of an on-policy order.
pub type Refs = (Vec<(u32, Episode)>, Option<String>);

/// Decodes the reference demonstrations of a rollout order and, for an on-policy order, the
/// learner's checkpoint path that follows them.
pub fn decode_refs(h: &OrderHeader, payload: &[u8], max_steps: usize) -> Result<Refs, WireError> {
    // Every reference takes its 48-byte head and at least one step: reserve no more than the
    // payload can hold, whatever count the header claims.
    let mut out = Vec::with_capacity((h.n_refs as usize).min(payload.len() / (48 + STEP_BYTES)));
    let mut at = 0;
    let need = |at: usize, n: usize| {
        if at + n > payload.len() {
            Err(bad(format!(
                "order payload ends at {} < {}",
                payload.len(),
                at + n
            )))
        } else {
            Ok(())
        }
    };
    for _ in 0..h.n_refs {
        need(at, 48)?;
        let demo_id = u64::from_le_bytes(payload[at..at + 8].try_into().map_err(|_| bad("id"))?);
        let index = u32::from_le_bytes(
            payload[at + 8..at + 12]
                .try_into()
                .map_err(|_| bad("index"))?,
        );
        let steps = u32::from_le_bytes(
            payload[at + 12..at + 16]
                .try_into()
                .map_err(|_| bad("steps"))?,
        ) as usize;
        if index >= h.n_demos || steps == 0 || steps > max_steps {
            return Err(bad(format!(
                "reference {index} of {} with {steps} steps",
                h.n_demos
            )));
        }
        let mut init = [0.0f32; 8];
        for (i, v) in init.iter_mut().enumerate() {
            *v = f32_at(payload, at + 16 + 4 * i);
        }
        at += 48;
        need(at, steps * STEP_BYTES)?;
        let (obs, actions) = read_steps(payload, at, steps)?;
        at += steps * STEP_BYTES;
        if !init.iter().all(|v| v.is_finite()) {
            return Err(bad("non-finite reference value"));
        }
        out.push((
            index,
            Episode {
                id: EpisodeId {
                    source: Source::Demo,
                    demo_id,
                    k: 0,
                },
                success: true,
                init,
                obs,
                actions,
            },
        ));
    }
    let model = if h.model_len > 0 {
        let n = h.model_len as usize;
        need(at, n)?;
        let p = std::str::from_utf8(&payload[at..at + n])
            .map_err(|_| bad("the learner's checkpoint path is not UTF-8"))?;
        Some(p.to_string())
    } else {
        None
    };
    Ok((out, model))
}

/// Writes reference demonstrations and then `tail` (an on-policy learner's path) into an order
/// payload.
pub fn write_refs_and(
    dst: &mut [core::mem::MaybeUninit<u8>],
    refs: &[(u32, &Episode)],
    tail: &[u8],
) -> usize {
    let at = write_refs(dst, refs);
    at + put_bytes(dst, at, tail)
}

/// FNV-1a of the configuration text: the hash orders carry.
pub fn config_hash(toml: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in toml.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::MaybeUninit;

    fn ep(n: usize) -> Episode {
        Episode {
            id: EpisodeId {
                source: Source::Field,
                demo_id: 7,
                k: 3,
            },
            success: true,
            init: [0.5; 8],
            obs: (0..n).map(|t| [t as f32; OBS_DIM]).collect(),
            actions: (0..n).map(|t| [-(t as f32); ACTION_DIM]).collect(),
        }
    }

    fn header(e: &Episode) -> ResultHeader {
        ResultHeader {
            version: WIRE_VERSION,
            kind: result_kind::ITEM,
            run_id: 9,
            source: 1,
            k: 3,
            demo_id: 7,
            steps: e.actions.len() as u32,
            init: e.init,
            eval_flags: if e.success { SUCCESS_FLAG } else { 0 },
            ..Default::default()
        }
    }

    #[test]
    fn item_round_trip() {
        let e = ep(4);
        let mut buf = vec![MaybeUninit::<u8>::uninit(); item_payload_len(4)];
        write_item_payload(&mut buf, &e);
        let bytes: Vec<u8> = buf.iter().map(|b| unsafe { b.assume_init() }).collect();
        let h = header(&e);
        check_result_header(&h, 9, 100).expect("valid");
        let (_, out) = decode_item(&h, &bytes).expect("decodes");
        assert_eq!(out.expect("kept"), e);
    }

    /// Regression: every kept episode used to decode as successful, so the on-policy rounds'
    /// `learner_succeeded` counted every episode.
    #[test]
    fn a_kept_failed_episode_decodes_as_failed() {
        let mut e = ep(3);
        e.success = false;
        let mut buf = vec![MaybeUninit::<u8>::uninit(); item_payload_len(3)];
        write_item_payload(&mut buf, &e);
        let bytes: Vec<u8> = buf.iter().map(|b| unsafe { b.assume_init() }).collect();
        let h = header(&e);
        let (_, out) = decode_item(&h, &bytes).expect("decodes");
        assert!(!out.expect("kept").success);
    }

    #[test]
    fn malformed_results_are_rejected() {
        let e = ep(4);
        let h = header(&e);
        assert!(matches!(
            check_result_header(&h, 8, 100),
            Err(WireError::Run { .. })
        ));
        let mut v = h;
        v.version = WIRE_VERSION + 1;
        assert!(matches!(
            check_result_header(&v, 9, 100),
            Err(WireError::Version { .. })
        ));
        let mut s = h;
        s.steps = 1000;
        assert!(check_result_header(&s, 9, 100).is_err());
        let mut nan = h;
        nan.init[2] = f32::NAN;
        assert!(check_result_header(&nan, 9, 100).is_err());
        assert!(decode_item(&h, &[0u8; 10]).is_err(), "short payload");
        let mut bytes = vec![0u8; item_payload_len(4)];
        bytes[8..12].copy_from_slice(&f32::INFINITY.to_le_bytes());
        assert!(decode_item(&h, &bytes).is_err(), "non-finite payload");
    }

    #[test]
    fn refs_round_trip_and_bounds() {
        let a = ep(3);
        let b = ep(5);
        let refs = [(0u32, &a), (4u32, &b)];
        let len = ref_len(&a) + ref_len(&b);
        let mut buf = vec![MaybeUninit::<u8>::uninit(); len];
        assert_eq!(write_refs(&mut buf, &refs), len);
        let bytes: Vec<u8> = buf.iter().map(|b| unsafe { b.assume_init() }).collect();
        let h = OrderHeader {
            version: WIRE_VERSION,
            kind: order_kind::ROLLOUTS,
            run_id: 1,
            count: 2,
            n_demos: 5,
            n_refs: 2,
            ..Default::default()
        };
        let (got, model) = decode_refs(&h, &bytes, 100).expect("decodes");
        assert_eq!(model, None);
        assert_eq!(got[1].0, 4);
        assert_eq!(got[1].1.obs, b.obs);
        let mut small = h;
        small.n_demos = 3;
        assert!(
            decode_refs(&small, &bytes, 100).is_err(),
            "index out of range"
        );
        assert!(
            decode_refs(&h, &bytes[..len - 1], 100).is_err(),
            "truncated"
        );
    }
}
