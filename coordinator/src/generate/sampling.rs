//! Recovery data by sampling strategy: the perturbed states the velocity field recovers from.
//!
//! `around`, `uniform` and `object` are per-rollout samplers (`worker::rollout`): a rollout job
//! whose configuration names the strategy. `on-policy` is DAgger with the field as the expert: a
//! sequence of rounds of a fixed size, each training an MLP learner on the demonstrations plus
//! everything gathered so far, then rolling it out on the pool (`JobKind::OnPolicy`) with every
//! visited state labelled by the field. Round r covers items `r·size .. (r+1)·size` of one job,
//! so a longer run extends a shorter one item for item (the data-efficiency curve relies on
//! that), and everything depends only on (config, seed, item).

use crate::Context;
use crate::exec::{Executor, Target};
use crate::generate::part::Part;
use crate::train::PolicyClass;
use crate::train::{TrainRequest, train_episodes};
use crate::util::progress;
use serde_json::json;
use std::path::Path;
use vfaug_protocol::episodes::Episode;
use vfaug_protocol::{Config, Strategy};
use vfaug_worker::job::JobKind;

/// The first `n` successful field rollouts around `demos` of the strategy in `cfg.field`
/// (`around`, `uniform` or `object`); an error if the attempt limit comes first.
pub fn field_recoveries(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    demos: &[Episode],
    n: u64,
    quiet: bool,
) -> crate::Result<Vec<Episode>> {
    let (out, _) = try_field_recoveries(cfg, exec, seed, demos, n, quiet)?;
    crate::ensure!(
        out.len() as u64 == n,
        "only {} of {n} {} rollouts succeeded",
        out.len(),
        cfg.field.strategy.name()
    );
    Ok(out)
}

/// [`field_recoveries`], returning what the attempt limit gave (fewer than `n` when the field
/// of `cfg` fails too often, as an ablation may) and the rollouts attempted.
pub fn try_field_recoveries(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    demos: &[Episode],
    n: u64,
    quiet: bool,
) -> crate::Result<(Vec<Episode>, u64)> {
    crate::ensure!(
        cfg.field.strategy != Strategy::OnPolicy,
        "on-policy recoveries need rounds of training: use on_policy_recoveries"
    );
    let pb = progress::bar(n, cfg.field.strategy.name(), quiet);
    let mut out = Vec::new();
    let kind = JobKind::Rollouts {
        demos: demos.to_vec(),
    };
    let target = Target::Kept {
        n,
        limit: crate::generate::plan::rollout_limit(n.max(1)),
    };
    let stats = exec.run(cfg, seed, &kind, target, &mut |r| {
        if let Ok(ep) = r.outcome {
            out.push(ep);
            pb.inc(1);
        }
        Ok(())
    })?;
    pb.finish_and_clear();
    Ok((out, stats.attempted))
}

/// On-policy rounds of `round_size` episodes each until `n` are gathered, continuing from
/// `have` (the episodes of earlier rounds of the same run). Learners are trained and saved under
/// `workdir` (one per round). Returns the log of the rounds.
#[allow(clippy::too_many_arguments)]
pub fn on_policy_recoveries(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    demos: &[Episode],
    have: &mut Vec<Episode>,
    n: u64,
    round_size: u64,
    workdir: &Path,
    quiet: bool,
) -> crate::Result<Vec<serde_json::Value>> {
    crate::ensure!(
        round_size > 0,
        "an on-policy round needs at least one episode"
    );
    crate::ensure!(
        (have.len() as u64).is_multiple_of(round_size),
        "{} earlier on-policy episodes are not whole rounds of {round_size}",
        have.len()
    );
    let mut log = Vec::new();
    while (have.len() as u64) < n {
        let start = have.len() as u64;
        let end = (start + round_size).min(n);
        let round = Round {
            start,
            end,
            size: round_size,
        };
        let (part, entry) = on_policy_round(cfg, exec, seed, demos, have, round, workdir, quiet)?;
        have.extend(part.set.episodes);
        log.push(entry);
    }
    Ok(log)
}

/// The items of one on-policy round.
#[derive(Debug, Clone, Copy)]
pub struct Round {
    /// First item (a multiple of `size`).
    pub start: u64,
    /// One past the last item.
    pub end: u64,
    /// Items per round.
    pub size: u64,
}

/// Round `start / size` of the on-policy phase: an MLP learner trained on `demos` and `have`
/// (the episodes of every earlier round, in item order), then rolled out on the round's items
/// (`JobKind::OnPolicy`) with every visited state labelled by the field. The learner is saved
/// under `workdir`. Returns the round's part (every item must come back as an episode) and its
/// log entry. `generate`, `merge` and `serve` all run the rounds through this function.
#[allow(clippy::too_many_arguments)]
pub fn on_policy_round(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    demos: &[Episode],
    have: &[Episode],
    round: Round,
    workdir: &Path,
    quiet: bool,
) -> crate::Result<(Part, serde_json::Value)> {
    let Round { start, end, size } = round;
    crate::ensure!(
        size > 0 && start.is_multiple_of(size) && start < end && have.len() as u64 == start,
        "on-policy round over items {start}..{end} (rounds of {size}) after {} earlier episodes",
        have.len()
    );
    std::fs::create_dir_all(workdir).with_context(|| format!("creating {}", workdir.display()))?;
    let op = &cfg.field.on_policy;
    let r = start / size;
    let mut data = demos.to_vec();
    data.extend(have.iter().cloned());
    let model = workdir.join(format!("learner-{r:03}"));
    let req = TrainRequest {
        class: PolicyClass::Mlp,
        epochs: op.epochs as usize,
        steps: None,
        seed,
        obs_horizon: None,
        dp: Default::default(),
        snapshots: Vec::new(),
        lr: None,
    };
    let label = format!("on-policy round {}", r + 1);
    let source = format!(
        "on-policy round {r} of seed {seed}: {} episodes",
        data.len()
    );
    let tj = train_episodes(&data, &source, &label, &model, req, None, quiet)?;
    let model = std::fs::canonicalize(&model)?;
    let beta = op.beta.powi(r as i32 + 1);
    let kind = JobKind::OnPolicy {
        demos: demos.to_vec(),
        model,
        beta,
    };
    let pb = progress::bar(end - start, &label, quiet);
    let (part, _) = Part::compute(
        cfg,
        exec,
        seed,
        &kind,
        Target::Range { start, end },
        &mut |_| pb.inc(1),
    )?;
    pb.finish_and_clear();
    let eps = &part.set.episodes;
    crate::ensure!(
        eps.len() as u64 == end - start,
        "on-policy round {}: {} of {} episodes came back",
        r + 1,
        eps.len(),
        end - start
    );
    // The header's success bit: whether the learner (mixed with the field) lifted the cube.
    let ok = eps.iter().filter(|e| e.success).count();
    let steps: usize = eps.iter().map(|e| e.actions.len()).sum();
    if !quiet {
        crate::note!(
            "on-policy round {}: β {beta:.3}, {ok}/{} episodes lifted the cube, {steps} labelled states",
            r + 1,
            end - start
        );
    }
    let entry = json!({
        "round": r + 1,
        "beta": beta,
        "episodes": end - start,
        "learner_succeeded": ok,
        "transitions": steps,
        "learner_final_loss": tj.final_loss,
    });
    Ok((part, entry))
}
