//! A shard's order on the pool's wire: its job kind written into the order's header and payload
//! by the coordinator ([`encode`]) and read back by the worker ([`decode`]). The header and
//! payload layouts are `vfaug_protocol::wire`'s; this is the one place a [`JobKind`] meets them,
//! so the two sides cannot drift apart.

use crate::eval::{Perturbation, Trigger};
use crate::job::{EvalSpec, JobKind};
use std::collections::BTreeSet;
use vfaug_protocol::episodes::{Episode, EpisodeId, Source};
use vfaug_protocol::wire::{self, OrderHeader, order_kind};

/// What an order carries besides its header, for one shard.
#[derive(Debug, Default)]
pub struct Payload<'a> {
    /// The whole payload when the order carries a checkpoint's path only (an evaluation).
    pub path: Vec<u8>,
    /// The demonstrations the shard's items refer to, by index in the job's list.
    pub refs: Vec<(u32, &'a Episode)>,
    /// Bytes after the refs: an on-policy round's learner checkpoint path.
    pub tail: Vec<u8>,
}

/// Fills `h`'s kind fields for `kind` and returns the payload of the shard of items
/// `first..first + count` (only the demonstrations those items refer to: item i uses demo
/// i mod n).
pub fn encode<'a>(kind: &'a JobKind, h: &mut OrderHeader, first: u64, count: u64) -> Payload<'a> {
    let mut p = Payload::default();
    match kind {
        JobKind::Eval {
            controller,
            perturbation,
        } => {
            h.kind = order_kind::EVAL;
            h.eval_step = perturbation.trigger.code();
            h.eval_radius = perturbation.cube_distance.unwrap_or(-1.0);
            h.eval_push = perturbation.push;
            h.controller = match controller {
                EvalSpec::Model(dir) => {
                    p.path = dir.display().to_string().into_bytes();
                    h.n_refs = p.path.len() as u32;
                    wire::controller::MODEL
                }
                EvalSpec::Scripted => wire::controller::SCRIPTED,
                EvalSpec::Field => wire::controller::FIELD,
            };
        }
        JobKind::Demos { random_start } => {
            h.kind = order_kind::DEMOS;
            h.random_start = *random_start as u32;
        }
        JobKind::Rollouts { demos } | JobKind::OnPolicy { demos, .. } => {
            h.kind = order_kind::ROLLOUTS;
            if let JobKind::OnPolicy { model, beta, .. } = kind {
                p.tail = model.display().to_string().into_bytes();
                h.model_len = p.tail.len() as u32;
                h.beta = *beta;
            }
            let n = demos.len() as u64;
            h.n_demos = n as u32;
            let idx: BTreeSet<u64> = (first..first + count).map(|i| i % n).collect();
            p.refs = idx
                .into_iter()
                .map(|j| (j as u32, &demos[j as usize]))
                .collect();
            h.n_refs = p.refs.len() as u32;
        }
    }
    p
}

/// The job kind of a shard order whose header was checked (`wire::check_order_header`), or why
/// the order is refused. `max_steps` bounds a referenced demonstration's length.
pub fn decode(h: &OrderHeader, payload: &[u8], max_steps: usize) -> Result<JobKind, String> {
    match h.kind {
        order_kind::DEMOS => Ok(JobKind::Demos {
            random_start: h.random_start != 0,
        }),
        order_kind::EVAL => {
            let controller = match h.controller {
                wire::controller::SCRIPTED => EvalSpec::Scripted,
                wire::controller::FIELD => EvalSpec::Field,
                _ => {
                    let n = (h.n_refs as usize).min(payload.len());
                    match std::str::from_utf8(&payload[..n]) {
                        Ok(p) => EvalSpec::Model(p.into()),
                        Err(_) => return Err("checkpoint path is not UTF-8".into()),
                    }
                }
            };
            let trigger = Trigger::from_code(h.eval_step)
                .ok_or_else(|| format!("trigger code {}", h.eval_step))?;
            Ok(JobKind::Eval {
                controller,
                perturbation: Perturbation {
                    trigger,
                    cube_distance: (h.eval_radius >= 0.0).then_some(h.eval_radius),
                    push: h.eval_push,
                },
            })
        }
        _ => {
            let (refs, model) =
                wire::decode_refs(h, payload, max_steps).map_err(|e| e.to_string())?;
            // Rebuild the job's demo list: only the referenced entries are needed, placed at
            // their index so item i → demo i mod n finds them.
            let n = h.n_demos as usize;
            let mut demos = vec![empty_episode(); n];
            for (i, ep) in refs {
                demos[i as usize] = ep;
            }
            let first = h.first_index;
            let needed_ok = (first..first + h.count)
                .all(|i| !demos[(i % n as u64) as usize].actions.is_empty());
            if !needed_ok {
                return Err("a rollout needs a reference the order does not carry".into());
            }
            Ok(match model {
                Some(model) => JobKind::OnPolicy {
                    demos,
                    model: model.into(),
                    beta: h.beta,
                },
                None => JobKind::Rollouts { demos },
            })
        }
    }
}

/// A placeholder for a demonstration the order does not carry (its items are another shard's).
pub(crate) fn empty_episode() -> Episode {
    Episode {
        id: EpisodeId {
            source: Source::Demo,
            demo_id: 0,
            k: 0,
        },
        success: false,
        init: [0.0; 8],
        obs: Vec::new(),
        actions: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::MaybeUninit;

    /// The bytes the coordinator's slot sends for `p` (`pool::slot::send_order`/`send_bytes`).
    fn bytes(p: &Payload<'_>) -> Vec<u8> {
        if !p.path.is_empty() {
            return p.path.clone();
        }
        let len = p.refs.iter().map(|(_, e)| wire::ref_len(e)).sum::<usize>() + p.tail.len();
        let mut buf = vec![MaybeUninit::<u8>::uninit(); len];
        wire::write_refs_and(&mut buf, &p.refs, &p.tail);
        // SAFETY: write_refs_and initialises every byte of the `len` it is given.
        buf.into_iter()
            .map(|b| unsafe { b.assume_init() })
            .collect()
    }

    /// Every job kind, written into an order by `encode` and read back by `decode`, is the job
    /// the coordinator meant, for the items of the shard (a rollout shard carries only the
    /// demonstrations its items use).
    #[test]
    fn every_job_kind_survives_its_order() {
        let demos: Vec<Episode> = (0..5)
            .map(|i| vfaug_protocol::fuzz::episode(Source::Demo, i, 0, 3 + i as usize))
            .collect();
        let p = Perturbation {
            trigger: Trigger::Grasp,
            cube_distance: Some(0.05),
            push: 0.0,
        };
        let kinds = [
            JobKind::Demos { random_start: true },
            JobKind::Eval {
                controller: EvalSpec::Field,
                perturbation: p,
            },
            JobKind::Eval {
                controller: EvalSpec::Model("/tmp/ckpt dir/model".into()),
                perturbation: Perturbation {
                    trigger: Trigger::Step(30),
                    cube_distance: None,
                    push: 0.05,
                },
            },
            JobKind::Rollouts {
                demos: demos.clone(),
            },
            JobKind::OnPolicy {
                demos: demos.clone(),
                model: "/tmp/learner".into(),
                beta: 0.25,
            },
        ];
        let (first, count) = (6u64, 2u64);
        for kind in kinds {
            let mut h = OrderHeader {
                first_index: first,
                count,
                ..Default::default()
            };
            let p = encode(&kind, &mut h, first, count);
            let got = decode(&h, &bytes(&p), 64).expect("decodes");
            match (&kind, &got) {
                (JobKind::Rollouts { demos: a }, JobKind::Rollouts { demos: b })
                | (JobKind::OnPolicy { demos: a, .. }, JobKind::OnPolicy { demos: b, .. }) => {
                    assert_eq!(b.len(), a.len());
                    // Items 6 and 7 use demos 1 and 2; the others are not sent.
                    for i in 0..a.len() {
                        if i == 1 || i == 2 {
                            assert_eq!(b[i], a[i], "demo {i}");
                        } else {
                            assert!(b[i].actions.is_empty(), "demo {i} not carried");
                        }
                    }
                    if let (
                        JobKind::OnPolicy { model, beta, .. },
                        JobKind::OnPolicy {
                            model: m, beta: bb, ..
                        },
                    ) = (&kind, &got)
                    {
                        assert_eq!((model, beta), (m, bb));
                    }
                }
                _ => assert_eq!(got, kind),
            }
        }
    }
}
