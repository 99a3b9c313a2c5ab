//! The resolve step: each command's flags turned into the library's options, once. The
//! configuration is loaded here, the seed defaulted here, the worker count checked here, and
//! the files a command starts from (a demo file) read here; the library's commands take the
//! result and never resolve an input again. Adding an input to every command is a field of
//! [`Common`] and a line of [`run`].

use super::generate::*;
use super::policy::*;
use super::service::*;
use super::{Common, PoolArgs, RenderArgs};
use vfaug_coordinator as lib;
use vfaug_coordinator::Context;
use vfaug_coordinator::commands as cmd;
use vfaug_coordinator::util::Run;
use vfaug_protocol::Config;

impl From<Variant> for lib::generate::plan::Variant {
    fn from(v: Variant) -> Self {
        match v {
            Variant::WoAug => Self::WoAug,
            Variant::WAug => Self::WAug,
            Variant::Rnd => Self::Rnd,
        }
    }
}

/// The Diffusion Policy's choices: the library's defaults where a flag is not given, each given
/// value checked.
fn dp_choice(a: DpArgs) -> lib::Result<lib::train::DpChoice> {
    let d = lib::train::DpChoice::default();
    let c = lib::train::DpChoice {
        denoiser: a.denoiser.map_or(d.denoiser, |v| match v {
            Denoiser::Unet => vfaug_policy::DenoiserKind::Unet,
            Denoiser::Resmlp => vfaug_policy::DenoiserKind::Resmlp,
        }),
        action_horizon: a.action_horizon.map_or(d.action_horizon, |h| h as usize),
        history_jump: a.history_jump.unwrap_or(d.history_jump),
        replan_jump: a.replan_jump.unwrap_or(d.replan_jump),
    };
    lib::ensure_usage!(
        (1..=16).contains(&c.action_horizon),
        "--action-horizon {} must be in 1..=16 (the chunk's length)",
        c.action_horizon
    );
    lib::ensure_usage!(
        (0.0..=1.0).contains(&c.history_jump),
        "--history-jump {} must be in [0, 1]",
        c.history_jump
    );
    lib::ensure_usage!(
        c.replan_jump.is_finite() && c.replan_jump >= 0.0,
        "--replan-jump {} must be a distance of at least 0 m",
        c.replan_jump
    );
    Ok(c)
}

impl From<PolicyClass> for lib::train::PolicyClass {
    fn from(v: PolicyClass) -> Self {
        match v {
            PolicyClass::Mlp => Self::Mlp,
            PolicyClass::Dp => Self::Dp,
        }
    }
}

impl From<ExportFormat> for lib::dataset::export::Format {
    fn from(v: ExportFormat) -> Self {
        match v {
            ExportFormat::Lerobot => Self::Lerobot,
            ExportFormat::Zarr => Self::Zarr,
            ExportFormat::Robomimic => Self::Robomimic,
        }
    }
}

impl From<Study> for lib::studies::Study {
    fn from(v: Study) -> Self {
        match v {
            Study::Table1 => Self::Table1,
            Study::Sampling => Self::Sampling,
            Study::DpCurve => Self::DpCurve,
        }
    }
}

impl From<PoolArgs> for lib::exec::Placement {
    fn from(a: PoolArgs) -> Self {
        Self {
            workers: a.workers,
            in_process: a.in_process,
            oversubscribe: a.oversubscribe,
            render_threads: None,
        }
    }
}

/// Where a dataset-writing command runs, with its camera images' threads.
fn placement(pool: PoolArgs, render: RenderArgs) -> lib::exec::Placement {
    lib::exec::Placement {
        render_threads: render.render_threads.map(|n| n as usize),
        ..pool.into()
    }
}

/// A command's flags resolved into the library's options.
pub trait Resolve {
    /// The library's options of the command.
    type Options;
    /// Loads, defaults and checks the inputs; the command then uses them as they are.
    fn resolve(self) -> lib::Result<Self::Options>;
}

/// The one place a run's configuration is loaded and its seed defaulted: `--config`, else the
/// command's own configuration (`augment`'s demo file, `stress`'s small job), else the built-in
/// one; `--seed`, else the command's own seed (the demo file's), else the configuration's
/// `run.seed`.
fn run(
    common: &Common,
    seed: Option<u64>,
    own_cfg: Option<Config>,
    own_seed: Option<u64>,
) -> lib::Result<Run> {
    let cfg = match own_cfg {
        Some(cfg) if common.config.is_none() => cfg,
        _ => lib::util::load_config(common.config.as_deref())?,
    };
    Ok(Run {
        seed: seed.or(own_seed).unwrap_or(cfg.run.seed),
        cfg,
        quiet: common.quiet,
    })
}

/// Where a run's items go, its worker count checked once against its configuration.
fn checked(placement: lib::exec::Placement, run: &Run) -> lib::Result<lib::exec::Placement> {
    placement.check(&run.cfg)?;
    Ok(placement)
}

impl Resolve for SimArgs {
    type Options = cmd::sim::SimOptions;

    fn resolve(self) -> lib::Result<cmd::sim::SimOptions> {
        let a = self;
        let run = run(&a.common, a.seed, None, None)?;
        Ok(cmd::sim::SimOptions {
            episodes: a.episodes,
            run,
        })
    }
}

impl Resolve for DemosArgs {
    type Options = cmd::demos::DemosOptions;

    fn resolve(self) -> lib::Result<cmd::demos::DemosOptions> {
        let a = self;
        let run = run(&a.common, a.seed, None, None)?;
        Ok(cmd::demos::DemosOptions {
            count: a.count,
            random_start: a.random_start,
            out: a.out,
            force: a.force,
            pool: checked(a.pool.into(), &run)?,
            run,
        })
    }
}

impl Resolve for AugmentArgs {
    type Options = cmd::augment::AugmentOptions;

    fn resolve(self) -> lib::Result<cmd::augment::AugmentOptions> {
        let a = self;
        let demo_set =
            vfaug_protocol::episodes::EpisodeSet::read(&a.demos).context("reading --demos")?;
        // The demo file's configuration is the default; not read when `--config` overrides it.
        let stored = match a.common.config {
            Some(_) => None,
            None => Some(Config::from_toml_str(
                &demo_set.config_toml,
                &a.demos.display().to_string(),
            )?),
        };
        let run = run(&a.common, a.seed, stored, Some(demo_set.seed))?;
        Ok(cmd::augment::AugmentOptions {
            demo_set,
            demos: a.demos,
            per_demo: a.per_demo,
            total: a.total,
            out: a.out,
            force: a.force,
            pool: checked(placement(a.pool, a.render), &run)?,
            run,
        })
    }
}

impl Resolve for GenerateArgs {
    type Options = cmd::generate::GenerateOptions;

    fn resolve(self) -> lib::Result<cmd::generate::GenerateOptions> {
        let a = self;
        let run = run(&a.common, a.seed, None, None)?;
        Ok(cmd::generate::GenerateOptions {
            variant: a.variant.into(),
            out: a.out,
            force: a.force,
            shard_index: a.shard_index,
            shard_count: a.shard_count,
            pool: checked(placement(a.pool, a.render), &run)?,
            run,
        })
    }
}

impl Resolve for MergeArgs {
    type Options = cmd::merge::MergeOptions;

    fn resolve(self) -> lib::Result<cmd::merge::MergeOptions> {
        let a = self;
        Ok(cmd::merge::MergeOptions {
            shards: a.shards,
            out: a.out,
            force: a.force,
            pool: placement(a.pool, a.render),
            quiet: a.quiet,
        })
    }
}

impl Resolve for VerifyArgs {
    type Options = cmd::verify::VerifyOptions;

    fn resolve(self) -> lib::Result<Self::Options> {
        Ok(Self::Options { path: self.path })
    }
}

impl Resolve for CleanArgs {
    type Options = cmd::clean::CleanOptions;

    fn resolve(self) -> lib::Result<cmd::clean::CleanOptions> {
        let a = self;
        Ok(cmd::clean::CleanOptions {
            dirs: a.dirs,
            dry_run: a.dry_run,
        })
    }
}

impl Resolve for ServeArgs {
    type Options = cmd::serve::ServeOptions;

    fn resolve(self) -> lib::Result<cmd::serve::ServeOptions> {
        let a = self;
        Ok(cmd::serve::ServeOptions {
            state_dir: a.state_dir,
            workers: a.workers,
            unit_items: a.unit_items,
            oversubscribe: a.oversubscribe,
            render_threads: a.render.render_threads.map(|n| n as usize),
            group_access: a.group_access,
        })
    }
}

impl Resolve for SubmitArgs {
    type Options = cmd::submit::SubmitOptions;

    fn resolve(self) -> lib::Result<cmd::submit::SubmitOptions> {
        let a = self;
        Ok(cmd::submit::SubmitOptions {
            job: a.job,
            variant: a.variant.into(),
            seed: a.seed,
            state_dir: a.state_dir,
        })
    }
}

impl Resolve for StatusArgs {
    type Options = cmd::status::StatusOptions;

    fn resolve(self) -> lib::Result<cmd::status::StatusOptions> {
        let a = self;
        Ok(cmd::status::StatusOptions {
            job: a.job,
            state_dir: a.state_dir,
        })
    }
}

impl Resolve for CancelArgs {
    type Options = cmd::cancel::CancelOptions;

    fn resolve(self) -> lib::Result<cmd::cancel::CancelOptions> {
        let a = self;
        Ok(cmd::cancel::CancelOptions {
            job: a.job,
            state_dir: a.state_dir,
        })
    }
}

impl Resolve for InspectArgs {
    type Options = cmd::inspect::InspectOptions;

    fn resolve(self) -> lib::Result<Self::Options> {
        Ok(Self::Options { file: self.file })
    }
}

impl Resolve for ExportArgs {
    type Options = cmd::export::ExportOptions;

    fn resolve(self) -> lib::Result<cmd::export::ExportOptions> {
        let a = self;
        Ok(cmd::export::ExportOptions {
            dataset: a.dataset,
            format: a.format.into(),
            out: a.out,
            force: a.force,
            quiet: a.quiet,
        })
    }
}

impl Resolve for TrainArgs {
    type Options = cmd::train::TrainOptions;

    fn resolve(self) -> lib::Result<cmd::train::TrainOptions> {
        let a = self;
        let run = run(&a.common, None, None, None)?;
        Ok(cmd::train::TrainOptions {
            steps: a.steps,
            dataset: a.dataset,
            policy: a.policy.into(),
            out: a.out,
            epochs: a.epochs,
            seed: a.seed,
            obs_horizon: a.obs_horizon,
            dp: dp_choice(a.dp)?,
            snapshot_at: a.snapshot_at,
            lr: a.lr,
            force: a.force,
            run,
        })
    }
}

impl Resolve for EvalArgs {
    type Options = cmd::eval::EvalOptions;

    fn resolve(self) -> lib::Result<cmd::eval::EvalOptions> {
        let a = self;
        let run = run(&a.common, a.seed, None, None)?;
        Ok(cmd::eval::EvalOptions {
            model: a.model,
            perturb_steps: a.perturb_steps,
            triggers: a.triggers,
            episodes: a.episodes,
            per_episode: a.per_episode,
            trace: a.trace,
            action_horizon: a.action_horizon.map(|h| h as usize),
            pool: checked(a.pool.into(), &run)?,
            run,
        })
    }
}

impl Resolve for ReproduceArgs {
    type Options = cmd::reproduce::ReproduceOptions;

    fn resolve(self) -> lib::Result<cmd::reproduce::ReproduceOptions> {
        let a = self;
        let run = run(&a.common, a.seed, None, None)?;
        Ok(cmd::reproduce::ReproduceOptions {
            study: a.study.into(),
            quick: a.quick,
            min_perturbed: a.min_perturbed,
            max_episodes: a.max_episodes,
            no_ablations: a.no_ablations,
            dp_arms: a.dp_arms,
            out: a.out,
            episodes: a.episodes,
            epochs: a.epochs,
            dp_epochs: a.dp_epochs,
            steps: a.steps,
            dp_steps: a.dp_steps,
            seeds: a.seeds,
            policies: a.policies.into_iter().map(Into::into).collect(),
            reuse_models: a.reuse_models,
            dp: dp_choice(a.dp)?,
            pool: checked(placement(a.pool, a.render), &run)?,
            run,
        })
    }
}

impl Resolve for StressArgs {
    type Options = cmd::stress::StressOptions;

    fn resolve(self) -> lib::Result<cmd::stress::StressOptions> {
        let a = self;
        // `stress` has no `Common` (its `--config` has its own default, its `--seed` a value).
        let common = Common {
            config: a.config,
            json: a.json,
            quiet: a.quiet,
        };
        let own = lib::faults::stress_config()?;
        Ok(cmd::stress::StressOptions {
            duration: a.duration,
            workers: a.workers,
            fault_interval_ms: a.fault_interval_ms,
            faults_per_round: a.faults_per_round,
            hang_timeout_ms: a.hang_timeout_ms,
            run: run(&common, Some(a.seed), Some(own), None)?,
        })
    }
}

impl Resolve for StressPolicyArgs {
    type Options = cmd::stress_policy::StressPolicyOptions;

    fn resolve(self) -> lib::Result<cmd::stress_policy::StressPolicyOptions> {
        let a = self;
        let run = run(&a.common, a.seed, None, None)?;
        Ok(cmd::stress_policy::StressPolicyOptions {
            model: a.model,
            steps: a.steps,
            radius: a.radius,
            push: a.push,
            episodes: a.episodes,
            label: a.label,
            out: a.out,
            pool: checked(a.pool.into(), &run)?,
            run,
        })
    }
}

impl Resolve for PlotTrajectoriesArgs {
    type Options = cmd::plot::PlotTrajectoriesOptions;

    fn resolve(self) -> lib::Result<cmd::plot::PlotTrajectoriesOptions> {
        let a = self;
        Ok(cmd::plot::PlotTrajectoriesOptions {
            dataset: a.dataset,
            out: a.out,
            demos: a.demos,
            force: a.force,
        })
    }
}

impl Resolve for BenchRenderArgs {
    type Options = cmd::bench::render::BenchRenderOptions;

    fn resolve(self) -> lib::Result<cmd::bench::render::BenchRenderOptions> {
        let a = self;
        let run = run(&a.common, None, None, None)?;
        Ok(cmd::bench::render::BenchRenderOptions {
            episodes: a.episodes,
            repeats: a.repeats,
            save_png: a.save_png,
            run,
        })
    }
}

impl Resolve for BenchTrainArgs {
    type Options = cmd::bench::train::BenchTrainOptions;

    fn resolve(self) -> lib::Result<cmd::bench::train::BenchTrainOptions> {
        let a = self;
        let run = run(&a.common, None, None, None)?;
        Ok(cmd::bench::train::BenchTrainOptions {
            dataset: a.dataset,
            epochs: a.epochs,
            calls: a.calls,
            dp: dp_choice(a.dp)?,
            policies: a.policies.into_iter().map(Into::into).collect(),
            run,
        })
    }
}

impl Resolve for BenchPoolArgs {
    type Options = cmd::bench::pool::BenchPoolOptions;

    fn resolve(self) -> lib::Result<cmd::bench::pool::BenchPoolOptions> {
        let a = self;
        let run = run(&a.common, None, None, None)?;
        for &n in &a.workers {
            lib::exec::check_pool_workers(&run.cfg, n)?;
        }
        Ok(cmd::bench::pool::BenchPoolOptions {
            demos: a.demos,
            rollouts: a.rollouts,
            workers: a.workers,
            repeats: a.repeats,
            rss: a.rss,
            run,
        })
    }
}

impl Resolve for BenchGenerateArgs {
    type Options = cmd::bench::generate::BenchGenerateOptions;

    fn resolve(self) -> lib::Result<cmd::bench::generate::BenchGenerateOptions> {
        let a = self;
        let run = run(&a.common, None, None, None)?;
        for &n in &a.workers {
            lib::exec::check_pool_workers(&run.cfg, n)?;
        }
        let reference_config = match &a.reference_config {
            Some(path) => Some((path.clone(), lib::util::load_config(Some(path))?)),
            None => None,
        };
        Ok(cmd::bench::generate::BenchGenerateOptions {
            workers: a.workers,
            repeats: a.repeats,
            reference: !a.no_reference,
            reference_config,
            sim_episodes: a.sim_episodes,
            run,
        })
    }
}

impl Resolve for BenchFieldArgs {
    type Options = cmd::bench::field::BenchFieldOptions;

    fn resolve(self) -> lib::Result<cmd::bench::field::BenchFieldOptions> {
        let a = self;
        let run = run(&a.common, None, None, None)?;
        Ok(cmd::bench::field::BenchFieldOptions {
            demos: a.demos,
            repeats: a.repeats,
            run,
        })
    }
}

impl Resolve for BenchPlanArgs {
    type Options = cmd::bench::plan::BenchPlanOptions;

    fn resolve(self) -> lib::Result<cmd::bench::plan::BenchPlanOptions> {
        let a = self;
        let run = run(&a.common, None, None, None)?;
        Ok(cmd::bench::plan::BenchPlanOptions {
            count: a.count,
            run,
        })
    }
}

impl Resolve for BenchSimArgs {
    type Options = cmd::bench::sim::BenchSimOptions;

    fn resolve(self) -> lib::Result<cmd::bench::sim::BenchSimOptions> {
        let a = self;
        let run = run(&a.common, None, None, None)?;
        Ok(cmd::bench::sim::BenchSimOptions {
            episodes: a.episodes,
            repeats: a.repeats,
            run,
        })
    }
}
