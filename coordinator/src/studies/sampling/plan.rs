//! The sizes and arms of the sampling study, and its field ablations.

use crate::studies::options::{Budget, ReproduceOptions};
use crate::train::PolicyClass;
use crate::train::eval::CellBudget;
use std::path::{Path, PathBuf};
use vfaug_protocol::episodes::Episode;
use vfaug_protocol::{Config, Strategy};
use vfaug_worker::eval::Trigger;

/// A source of recovery data: a sampling strategy, or random-start demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Arm {
    Strategy(Strategy),
    Rnd,
}

impl Arm {
    /// Every field strategy, then `rnd`.
    pub(crate) fn all() -> Vec<Arm> {
        Strategy::ALL
            .iter()
            .map(|&s| Arm::Strategy(s))
            .chain([Arm::Rnd])
            .collect()
    }

    pub(crate) fn from_name(name: &str) -> Option<Arm> {
        Self::all().into_iter().find(|a| a.name() == name)
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Arm::Strategy(s) => s.name(),
            Arm::Rnd => "rnd",
        }
    }
}

/// The sizes of a study.
#[derive(Debug, Clone)]
pub(crate) struct Plan {
    pub(crate) demos: u64,
    pub(crate) recoveries: u64,
    pub(crate) round_size: u64,
    pub(crate) curve: Vec<u64>,
    pub(crate) mlp_train: Budget,
    pub(crate) dp_train: Budget,
    pub(crate) seeds: u64,
    pub(crate) on_policy_epochs: u32,
    /// A cell of one training seed's MLP of an equal-budget arm.
    pub(crate) mlp_budget: CellBudget,
    /// A cell of one training seed's DP of an equal-budget arm.
    pub(crate) dp_budget: CellBudget,
    /// A cell of the curve's and the ablations' single MLPs.
    pub(crate) single_budget: CellBudget,
    pub(crate) triggers: Vec<Trigger>,
    /// The Diffusion Policy's network and training choices.
    pub(crate) dp: crate::train::DpChoice,
    /// The arms a Diffusion Policy is trained on (`--dp-arms`; default all).
    pub(crate) dp_arms: Vec<Arm>,
}

impl Plan {
    pub(crate) fn new(args: &ReproduceOptions) -> crate::Result<Self> {
        let q = args.quick;
        let seeds = args.seeds.unwrap_or(if q { 1 } else { 3 });
        // The protocol's cells (docs/protocol.md): the seeds of an arm together hold >= 300
        // (MLP) / >= 100 (DP) really-perturbed episodes; a single-model cell (curve,
        // ablations) holds the MLP's 300 on its own.
        let pooled = |full: u64| args.min_perturbed.unwrap_or(if q { 5 } else { full });
        let max = |full: u64| args.max_episodes.unwrap_or(if q { 12 } else { full });
        let steps: &[u32] = &[0, 30, 50, 70, 90];
        let mut triggers: Vec<Trigger> = steps.iter().map(|&t| Trigger::Step(t)).collect();
        triggers.extend(Trigger::EVENTS);
        let dp_arms = match &args.dp_arms {
            None => Arm::all(),
            Some(names) => names
                .iter()
                .map(|n| {
                    Arm::from_name(n).ok_or_else(|| {
                        crate::Error::Usage(format!(
                            "--dp-arms: unknown arm `{n}` (expected some of {})",
                            Arm::all()
                                .iter()
                                .map(|a| a.name())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ))
                    })
                })
                .collect::<crate::Result<Vec<_>>>()?,
        };
        Ok(Self {
            demos: if q { 10 } else { 200 },
            recoveries: if q { 20 } else { 500 },
            round_size: if q { 10 } else { 100 },
            curve: if q {
                vec![0, 10, 20, 40]
            } else {
                vec![0, 100, 250, 500, 1000]
            },
            // Every arm trains the same optimizer steps; epochs only when asked for.
            mlp_train: Budget::of(
                args.epochs,
                args.steps,
                if q {
                    40
                } else {
                    crate::train::PolicyClass::Mlp.default_steps()
                },
            ),
            dp_train: Budget::of(
                args.dp_epochs,
                args.dp_steps,
                if q {
                    15
                } else {
                    crate::train::PolicyClass::Dp.default_steps()
                },
            ),
            seeds,
            on_policy_epochs: if q { 3 } else { 40 },
            mlp_budget: CellBudget {
                min_perturbed: pooled(300).div_ceil(seeds.max(1)),
                max_episodes: max(600),
            },
            dp_budget: CellBudget {
                min_perturbed: pooled(100).div_ceil(seeds.max(1)),
                max_episodes: max(300),
            },
            single_budget: CellBudget {
                min_perturbed: pooled(300),
                max_episodes: max(600),
            },
            triggers,
            dp: args.dp,
            dp_arms,
        })
    }

    /// Whether an equal-budget model of `class` is trained on `arm`.
    pub(crate) fn trains(&self, class: PolicyClass, arm: Arm) -> bool {
        class != PolicyClass::Dp || self.dp_arms.contains(&arm)
    }

    pub(crate) fn curve_max(&self) -> u64 {
        self.curve
            .iter()
            .copied()
            .max()
            .unwrap_or(0)
            .max(self.recoveries)
    }
}

/// A field ablation: a name, the parameter and the change.
pub(crate) struct Ablation {
    pub(crate) parameter: &'static str,
    pub(crate) value: String,
    pub(crate) apply: Box<dyn Fn(&mut Config)>,
}

pub(crate) fn ablations(quick: bool) -> Vec<Ablation> {
    let mut v: Vec<Ablation> = Vec::new();
    let mut add = |parameter: &'static str, value: &str, apply: Box<dyn Fn(&mut Config)>| {
        v.push(Ablation {
            parameter,
            value: value.to_string(),
            apply,
        })
    };
    add("alpha", "2", Box::new(|c| c.field.alpha = 2.0));
    add(
        "capture_tol",
        "none (no gating)",
        Box::new(|c| {
            c.field.capture_tol = 1.0;
            c.field.capture_yaw_deg = 180.0;
        }),
    );
    if quick {
        return v;
    }
    add("alpha", "12", Box::new(|c| c.field.alpha = 12.0));
    add(
        "capture_tol",
        "0.004",
        Box::new(|c| c.field.capture_tol = 0.004),
    );
    add(
        "capture_tol",
        "0.016",
        Box::new(|c| c.field.capture_tol = 0.016),
    );
    add(
        "cone_slope",
        "0 (no cone)",
        Box::new(|c| c.field.cone_slope = 0.0),
    );
    add("cone_slope", "4", Box::new(|c| c.field.cone_slope = 4.0));
    add(
        "radius",
        "[0.01, 0.05]",
        Box::new(|c| c.field.radius = [0.01, 0.05]),
    );
    add(
        "radius",
        "[0.05, 0.15]",
        Box::new(|c| c.field.radius = [0.05, 0.15]),
    );
    v
}

/// Where training seed `i`'s equal-budget model of `class` on `arm` is saved.
pub(crate) fn model_dir(models: &Path, arm: &str, class: PolicyClass, i: u64) -> PathBuf {
    models.join(format!("equal-{arm}-{}-s{i}", class.name()))
}

/// How many of `recs` (in order) have the total transitions closest to `want` (all of them if
/// even all fall short).
pub(crate) fn recoveries_for(recs: &[Episode], want: usize) -> usize {
    let mut sum = 0usize;
    for (i, e) in recs.iter().enumerate() {
        let next = sum + e.actions.len();
        if next >= want {
            // The nearer of stopping before this one and taking it.
            return if want - sum < next - want { i } else { i + 1 };
        }
        sum = next;
    }
    recs.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(len: usize) -> Episode {
        Episode {
            id: vfaug_protocol::episodes::EpisodeId {
                source: vfaug_protocol::episodes::Source::Field,
                demo_id: 0,
                k: 0,
            },
            success: true,
            init: Default::default(),
            obs: Vec::new(),
            actions: vec![[0.0; vfaug_protocol::layout::ACTION_DIM]; len],
        }
    }

    #[test]
    fn recoveries_come_closest_to_the_wanted_transitions() {
        let recs: Vec<Episode> = [10, 10, 10, 10].iter().map(|&n| ep(n)).collect();
        assert_eq!(recoveries_for(&recs, 20), 2);
        assert_eq!(recoveries_for(&recs, 24), 2);
        assert_eq!(recoveries_for(&recs, 26), 3);
        assert_eq!(recoveries_for(&recs, 0), 0);
        // Not enough: all of them.
        assert_eq!(recoveries_for(&recs, 100), 4);
    }
}
