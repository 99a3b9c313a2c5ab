//! The paper's three datasets ("w/o aug", "w/ aug", "rnd") built on one executor and streamed
//! into an MCAP file, phase by phase as [`crate::generate::plan::phases`] plans them.

use crate::dataset::mcap::DatasetWriter;
use crate::exec::{ExecStats, Executor};
use crate::generate::demos::build_demo_set;
use crate::generate::part::PhaseWalk;
use crate::generate::plan::{PhaseKind, PhaseSpec, Variant, phases};
use crate::generate::rollouts::stream_rollouts;
use crate::generate::summary::Built;
use crate::util::progress;
use std::path::Path;
use vfaug_protocol::Config;

/// What a build produced.
#[derive(Debug, Clone)]
pub struct Generated {
    /// What the phases kept and the counts written.
    pub built: Built,
    /// Executor statistics, summed over the phases.
    pub exec: ExecStats,
}

/// Builds the dataset of a variant on `exec` and streams it into `path`. `quiet` hides the
/// progress bars; the per-phase lines go to `rep`.
pub fn build_variant(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    variant: Variant,
    path: &Path,
    quiet: bool,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<Generated> {
    // The run's plan, the one that shards, merge and serve walk too.
    let plan = phases(cfg, variant);
    let (demo_phase, next) = (plan[0], plan.get(1).copied());
    let PhaseKind::Demos {
        random_start: random,
    } = demo_phase.kind
    else {
        crate::bail!("a run starts with its demonstrations");
    };
    let n_demos = demo_phase.want;
    let pb = progress::bar(n_demos, "demos", quiet);
    // The demonstrations go into the file as they are merged. Written at the first rollout
    // instead, they held the coordinator off dispatching for 0.1 s of a 2.5 s pool run while
    // its workers ran dry (docs/generation-speed.md, "2026-12-18: what was left besides the physics").
    let mut w = DatasetWriter::for_run(path, cfg, seed)?;
    w.use_executor(exec)?;
    let (set, mut es, _) = build_demo_set(
        cfg,
        exec,
        seed,
        demo_phase.target(),
        random,
        |ep| w.write(ep),
        || pb.inc(1),
    )?;
    pb.finish_and_clear();
    let demos_kept = set.episodes.len() as u64;
    crate::ensure!(
        demos_kept == n_demos,
        "only {demos_kept} of {n_demos} demonstrations succeeded in {} attempts",
        set.attempted
    );
    {
        rep.line(format!(
            "demos: {demos_kept} kept of {} planned ({} start)",
            set.attempted,
            if random { "random" } else { "home" }
        ));
    }
    let (mut rollouts, mut rounds) = (None, None);
    if let Some(
        spec @ PhaseSpec {
            kind: PhaseKind::OnPolicy { .. },
            ..
        },
    ) = next
    {
        // DAgger rounds: the learners are intermediate, trained beside the output and removed.
        let mut walk = PhaseWalk::new(spec, true);
        let log = crate::generate::walk::walk_on_policy(
            cfg,
            exec,
            seed,
            &set.episodes,
            &mut walk,
            &mut w,
            &path.with_extension("learners.tmp"),
            quiet,
            &mut |_, round| round(),
        )?;
        walk.finish()?;
        rounds = Some(log);
    } else if let Some(spec) = next {
        let pb = progress::bar(spec.want, "rollouts", quiet);
        let target = spec.target();
        let (stats, res) =
            stream_rollouts(cfg, exec, &set.episodes, &[], seed, target, &mut w, |ok| {
                if ok {
                    pb.inc(1)
                }
            })?;
        pb.finish_and_clear();
        es.add(&res);
        let kept = stats.totals().1;
        crate::ensure!(
            kept == spec.want,
            "only {kept} of {} rollouts succeeded in {} attempts",
            spec.want,
            stats.totals().0
        );
        let report = stats.report();
        rep.line(report.line());
        rollouts = Some(report);
    }
    let counts = w.finish()?;
    Ok(Generated {
        built: Built {
            variant,
            seed,
            demos: (set.attempted as u64, demos_kept),
            strategy: next.map(|_| cfg.field.strategy.name().to_string()),
            rollouts,
            on_policy_rounds: rounds,
            counts,
        },
        exec: es,
    })
}
