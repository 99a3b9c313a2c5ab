//! The sizes and arms of the sampling study, and its field ablations.

use crate::studies::options::{Budget, ReproduceOptions};
use crate::train::eval::CellBudget;
use vfaug_protocol::{Config, Strategy};
use vfaug_worker::eval::Trigger;

/// A source of recovery data: a sampling strategy, or random-start demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Arm {
    Strategy(Strategy),
    Rnd,
}

impl Arm {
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
    pub(crate) mlp_budget: CellBudget,
    pub(crate) dp_budget: CellBudget,
    pub(crate) triggers: Vec<Trigger>,
}

impl Plan {
    pub(crate) fn new(args: &ReproduceOptions) -> Self {
        let q = args.quick;
        let min = args.min_perturbed.unwrap_or(if q { 5 } else { 100 });
        let max = |full: u64| args.max_episodes.unwrap_or(if q { 12 } else { full });
        let steps: &[u32] = &[0, 30, 50, 70, 90];
        let mut triggers: Vec<Trigger> = steps.iter().map(|&t| Trigger::Step(t)).collect();
        triggers.extend(Trigger::EVENTS);
        Self {
            demos: if q { 10 } else { 200 },
            recoveries: if q { 20 } else { 500 },
            round_size: if q { 10 } else { 100 },
            curve: if q {
                vec![0, 10, 20, 40]
            } else {
                vec![0, 100, 250, 500, 1000]
            },
            // Every arm trains the same optimizer steps; epochs only when asked for.
            mlp_train: Budget::of(args.epochs, args.steps, if q { 40 } else { 15_000 }),
            dp_train: Budget::of(args.dp_epochs, args.dp_steps, if q { 15 } else { 5_000 }),
            seeds: args.seeds.unwrap_or(if q { 1 } else { 3 }),
            on_policy_epochs: if q { 3 } else { 40 },
            mlp_budget: CellBudget {
                min_perturbed: min,
                max_episodes: max(600),
            },
            dp_budget: CellBudget {
                min_perturbed: min,
                max_episodes: max(300),
            },
            triggers,
        }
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
