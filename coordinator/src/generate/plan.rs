//! The plan of a run: its phases, what each keeps and how many items it may try. `generate`
//! (sharded or not), `merge` and `serve` all walk this one plan, so the same configuration gives
//! the same dataset on every path.

use crate::exec::Target;
use std::path::PathBuf;
use vfaug_protocol::Config;
use vfaug_protocol::episodes::Episode;
use vfaug_worker::job::JobKind;

/// The paper's datasets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// 200 planned demonstrations from the home pose.
    WoAug,
    /// The same 200 demonstrations + 500 velocity-field rollouts.
    WAug,
    /// 700 planned demonstrations from random starts.
    Rnd,
}

impl Variant {
    /// Every variant, in the paper's order.
    pub const ALL: [Variant; 3] = [Variant::WoAug, Variant::WAug, Variant::Rnd];

    /// The name used in summaries and tables (`w/ aug`).
    pub fn name(self) -> &'static str {
        match self {
            Self::WoAug => "w/o aug",
            Self::WAug => "w/ aug",
            Self::Rnd => "rnd",
        }
    }

    /// The name on the command line, in manifests and job files (`w-aug`).
    pub fn arg(self) -> &'static str {
        match self {
            Self::WoAug => "wo-aug",
            Self::WAug => "w-aug",
            Self::Rnd => "rnd",
        }
    }

    /// The variant whose [`Variant::arg`] is `s`.
    pub fn from_arg(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|v| v.arg() == s)
    }
}

/// What a phase computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PhaseKind {
    /// Planned demonstrations (from random starts for the "rnd" baseline).
    Demos {
        /// Random starts instead of the home pose.
        random_start: bool,
    },
    /// Field rollouts from perturbed states around the demonstrations.
    Rollouts,
    /// DAgger rounds (`field.strategy = "on-policy"`): each round's learner is trained on the
    /// demonstrations and every earlier round, so the rounds run one after the other, never
    /// split between shards: a shard computes the phases before, `merge` runs the rounds.
    OnPolicy {
        /// Items of one round (the last round may be shorter).
        round_size: u64,
    },
}

/// One phase of a variant: which job, and how many of its items are kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PhaseSpec {
    /// What it computes.
    pub kind: PhaseKind,
    /// Successful items kept.
    pub want: u64,
    /// Items attempted at most.
    pub limit: u64,
}

impl PhaseSpec {
    /// The phase's name (in manifests, part files and progress).
    pub fn name(&self) -> &'static str {
        match self.kind {
            PhaseKind::Demos { .. } => "demos",
            PhaseKind::Rollouts => "rollouts",
            PhaseKind::OnPolicy { .. } => "on-policy",
        }
    }

    /// The target `generate` runs this phase with.
    pub fn target(&self) -> Target {
        Target::Kept {
            n: self.want,
            limit: self.limit,
        }
    }

    /// The job of this phase, given the demonstrations kept by the phase before. For on-policy
    /// rounds this is the job's shape only (item ids and outcomes); each round's job, with its
    /// learner, is made by [`crate::generate::sampling::on_policy_round`].
    pub fn kind(&self, demos: &[Episode]) -> JobKind {
        match self.kind {
            PhaseKind::Demos { random_start } => JobKind::Demos { random_start },
            PhaseKind::Rollouts => JobKind::Rollouts {
                demos: demos.to_vec(),
            },
            PhaseKind::OnPolicy { .. } => JobKind::OnPolicy {
                demos: demos.to_vec(),
                model: PathBuf::new(),
                beta: 0.0,
            },
        }
    }

    /// Whether shards split this phase's items (the last phase, unless its items depend on
    /// each other).
    pub fn sliced(&self) -> bool {
        !matches!(self.kind, PhaseKind::OnPolicy { .. })
    }

    /// The items a sharded run splits between its shards: the target plus a margin of 10 %
    /// (and 8) for failed items. The default configuration keeps all 200 demonstrations and
    /// ~99 % of its rollouts (measured: 202 of the 203 items 405..608 of a 3-way split), so the
    /// margin costs ~10 % redundant rollouts and a merge practically never computes items
    /// itself; a configuration with a lower acceptance rate still merges to the same file, with
    /// the merge computing the shortfall.
    pub fn planned_items(&self) -> u64 {
        (self.want + self.want / 10 + 8).min(self.limit)
    }
}

/// Demonstrations attempted at most for `n` kept.
pub fn demo_limit(n: u64) -> u64 {
    2 * n + 10
}

/// Rollouts attempted at most for `n` kept.
pub fn rollout_limit(n: u64) -> u64 {
    20 * n
}

/// The phases of `variant`, in order: the one plan that `generate` (sharded or not), `merge`
/// and `serve` all walk, so the same configuration gives the same dataset on every path.
pub fn phases(cfg: &Config, variant: Variant) -> Vec<PhaseSpec> {
    let d = &cfg.dataset;
    let demos = |n: u64, random_start| PhaseSpec {
        kind: PhaseKind::Demos { random_start },
        want: n,
        limit: demo_limit(n),
    };
    match variant {
        Variant::WoAug => vec![demos(d.demos, false)],
        Variant::Rnd => vec![demos(d.rnd_demos, true)],
        Variant::WAug if cfg.field.strategy == vfaug_protocol::Strategy::OnPolicy => {
            let rounds = cfg.field.on_policy.rounds.max(1) as u64;
            vec![
                demos(d.demos, false),
                PhaseSpec {
                    kind: PhaseKind::OnPolicy {
                        round_size: d.rollouts.div_ceil(rounds).max(1),
                    },
                    // Every on-policy item comes back as an episode (a round fails otherwise).
                    want: d.rollouts,
                    limit: d.rollouts,
                },
            ]
        }
        Variant::WAug => vec![
            demos(d.demos, false),
            PhaseSpec {
                kind: PhaseKind::Rollouts,
                want: d.rollouts,
                limit: rollout_limit(d.rollouts),
            },
        ],
    }
}

/// An upper estimate of the dataset `variant` writes, in bytes: every kept trajectory at the
/// longest episode, at a step's size with the scene (314 bytes a transition measured, with the
/// scene, on a 49,553-transition dataset), plus the cameras' raw images. The default dataset
/// comes to 53 MiB against ~20 MB written; good enough to refuse a disk that cannot hold it.
pub fn dataset_bytes_upper(cfg: &Config, variant: Variant) -> u64 {
    let d = &cfg.dataset;
    let steps = cfg.task.horizon.max(cfg.field.max_steps) as u64;
    let mut per_step: u64 = if d.scene { 400 } else { 200 };
    if d.cameras.enabled {
        let px = d.cameras.width as u64 * d.cameras.height as u64;
        // Two cameras, RGB and (if asked) 32-bit depth.
        per_step += 2 * px * (3 + if d.cameras.depth { 4 } else { 0 });
    }
    phases(cfg, variant)
        .iter()
        .map(|p| p.want * steps * per_step)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(toml: &str) -> Config {
        Config::from_toml_str(toml, "test").expect("config")
    }

    #[test]
    fn variants_round_trip_their_argument_names() {
        for v in Variant::ALL {
            assert_eq!(Variant::from_arg(v.arg()), Some(v));
        }
        assert_eq!(Variant::from_arg("w/ aug"), None);
    }

    #[test]
    fn each_variant_plans_its_phases_with_one_stopping_rule() {
        let c = cfg("[dataset]\ndemos = 7\nrollouts = 30\nrnd_demos = 11\n");
        let p = phases(&c, Variant::WoAug);
        assert_eq!(p.len(), 1);
        assert_eq!(
            p[0].kind,
            PhaseKind::Demos {
                random_start: false
            }
        );
        assert_eq!((p[0].want, p[0].limit), (7, demo_limit(7)));
        let p = phases(&c, Variant::Rnd);
        assert_eq!(p[0].kind, PhaseKind::Demos { random_start: true });
        assert_eq!((p[0].want, p[0].limit), (11, 32));
        let p = phases(&c, Variant::WAug);
        assert_eq!(p.len(), 2);
        assert_eq!(p[1].kind, PhaseKind::Rollouts);
        assert_eq!((p[1].want, p[1].limit), (30, rollout_limit(30)));
        assert!(p[1].sliced());
        // The margin a sharded run plans for failed items, capped by the limit.
        assert_eq!(p[1].planned_items(), 30 + 3 + 8);
        assert_eq!(
            p.iter().map(|s| s.name()).collect::<Vec<_>>(),
            ["demos", "rollouts"]
        );
    }

    #[test]
    fn on_policy_rounds_are_one_unsliced_phase() {
        let c = cfg(
            "[dataset]\ndemos = 4\nrollouts = 10\n[field]\nstrategy = \"on-policy\"\n\
             [field.on_policy]\nrounds = 3\n",
        );
        let p = phases(&c, Variant::WAug);
        assert_eq!(p[1].kind, PhaseKind::OnPolicy { round_size: 4 });
        assert_eq!((p[1].want, p[1].limit), (10, 10));
        assert!(!p[1].sliced());
        assert_eq!(p[1].name(), "on-policy");
    }
}
