//! The flags turned into the library's option types: the one place where the two meet.

use super::generate::*;
use super::policy::*;
use super::service::*;
use super::{Common, PoolArgs, RenderArgs};
use vfaug_coordinator as lib;

impl From<Variant> for lib::generate::plan::Variant {
    fn from(v: Variant) -> Self {
        match v {
            Variant::WoAug => Self::WoAug,
            Variant::WAug => Self::WAug,
            Variant::Rnd => Self::Rnd,
        }
    }
}

impl From<DpArgs> for lib::train::DpChoice {
    fn from(a: DpArgs) -> Self {
        let d = Self::default();
        Self {
            denoiser: a.denoiser.map_or(d.denoiser, |v| match v {
                Denoiser::Unet => vfaug_policy::DenoiserKind::Unet,
                Denoiser::Resmlp => vfaug_policy::DenoiserKind::Resmlp,
            }),
            action_horizon: a.action_horizon.map_or(d.action_horizon, |h| h as usize),
            history_jump: a.history_jump.unwrap_or(d.history_jump),
            replan_jump: a.replan_jump.unwrap_or(d.replan_jump),
            rel_yaw: a.rel_yaw || d.rel_yaw,
            hide_gripper_target: a.hide_gripper_target || d.hide_gripper_target,
        }
    }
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

impl From<Common> for lib::util::Common {
    fn from(a: Common) -> Self {
        Self {
            config: a.config,
            quiet: a.quiet,
        }
    }
}

impl From<SimArgs> for lib::generate::sim::SimOptions {
    fn from(a: SimArgs) -> Self {
        Self {
            episodes: a.episodes,
            seed: a.seed,
            common: a.common.into(),
        }
    }
}

impl From<DemosArgs> for lib::generate::demos::DemosOptions {
    fn from(a: DemosArgs) -> Self {
        Self {
            count: a.count,
            random_start: a.random_start,
            seed: a.seed,
            out: a.out,
            force: a.force,
            pool: a.pool.into(),
            common: a.common.into(),
        }
    }
}

impl From<AugmentArgs> for lib::generate::augment::AugmentOptions {
    fn from(a: AugmentArgs) -> Self {
        Self {
            demos: a.demos,
            per_demo: a.per_demo,
            total: a.total,
            seed: a.seed,
            out: a.out,
            force: a.force,
            pool: placement(a.pool, a.render),
            common: a.common.into(),
        }
    }
}

impl From<GenerateArgs> for lib::shard::GenerateOptions {
    fn from(a: GenerateArgs) -> Self {
        Self {
            variant: a.variant.into(),
            seed: a.seed,
            out: a.out,
            force: a.force,
            shard_index: a.shard_index,
            shard_count: a.shard_count,
            pool: placement(a.pool, a.render),
            common: a.common.into(),
        }
    }
}

impl From<MergeArgs> for lib::shard::merge::MergeOptions {
    fn from(a: MergeArgs) -> Self {
        Self {
            shards: a.shards,
            out: a.out,
            force: a.force,
            pool: placement(a.pool, a.render),
            quiet: a.quiet,
        }
    }
}

impl From<VerifyArgs> for lib::shard::verify::VerifyOptions {
    fn from(a: VerifyArgs) -> Self {
        Self { path: a.path }
    }
}

impl From<CleanArgs> for lib::clean::CleanOptions {
    fn from(a: CleanArgs) -> Self {
        Self {
            dirs: a.dirs,
            dry_run: a.dry_run,
        }
    }
}

impl From<ServeArgs> for lib::serve::ServeOptions {
    fn from(a: ServeArgs) -> Self {
        Self {
            state_dir: a.state_dir,
            workers: a.workers,
            unit_items: a.unit_items,
            oversubscribe: a.oversubscribe,
            render_threads: a.render.render_threads.map(|n| n as usize),
            group_access: a.group_access,
        }
    }
}

impl From<SubmitArgs> for lib::serve::client::SubmitOptions {
    fn from(a: SubmitArgs) -> Self {
        Self {
            job: a.job,
            variant: a.variant.into(),
            seed: a.seed,
            state_dir: a.state_dir,
        }
    }
}

impl From<StatusArgs> for lib::serve::client::StatusOptions {
    fn from(a: StatusArgs) -> Self {
        Self {
            job: a.job,
            state_dir: a.state_dir,
        }
    }
}

impl From<CancelArgs> for lib::serve::client::CancelOptions {
    fn from(a: CancelArgs) -> Self {
        Self {
            job: a.job,
            state_dir: a.state_dir,
        }
    }
}

impl From<InspectArgs> for lib::dataset::inspect::InspectOptions {
    fn from(a: InspectArgs) -> Self {
        Self { file: a.file }
    }
}

impl From<ExportArgs> for lib::dataset::export::ExportOptions {
    fn from(a: ExportArgs) -> Self {
        Self {
            dataset: a.dataset,
            format: a.format.into(),
            out: a.out,
            force: a.force,
            quiet: a.quiet,
        }
    }
}

impl From<TrainArgs> for lib::train::TrainOptions {
    fn from(a: TrainArgs) -> Self {
        Self {
            steps: a.steps,
            dataset: a.dataset,
            policy: a.policy.into(),
            out: a.out,
            epochs: a.epochs,
            seed: a.seed,
            obs_horizon: a.obs_horizon,
            dp: a.dp.into(),
            snapshot_at: a.snapshot_at,
            lr: a.lr,
            force: a.force,
            common: a.common.into(),
        }
    }
}

impl From<EvalArgs> for lib::train::eval::EvalOptions {
    fn from(a: EvalArgs) -> Self {
        Self {
            model: a.model,
            perturb_steps: a.perturb_steps,
            triggers: a.triggers,
            episodes: a.episodes,
            seed: a.seed,
            per_episode: a.per_episode,
            trace: a.trace,
            action_horizon: a.action_horizon.map(|h| h as usize),
            pool: a.pool.into(),
            common: a.common.into(),
        }
    }
}

impl From<ReproduceArgs> for lib::studies::ReproduceOptions {
    fn from(a: ReproduceArgs) -> Self {
        Self {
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
            dp: a.dp.into(),
            seed: a.seed,
            pool: placement(a.pool, a.render),
            common: a.common.into(),
        }
    }
}

impl From<StressArgs> for lib::faults::StressOptions {
    fn from(a: StressArgs) -> Self {
        Self {
            duration: a.duration,
            workers: a.workers,
            fault_interval_ms: a.fault_interval_ms,
            faults_per_round: a.faults_per_round,
            hang_timeout_ms: a.hang_timeout_ms,
            seed: a.seed,
            config: a.config,
            quiet: a.quiet,
        }
    }
}

impl From<StressPolicyArgs> for lib::studies::stress_policy::StressPolicyOptions {
    fn from(a: StressPolicyArgs) -> Self {
        Self {
            model: a.model,
            steps: a.steps,
            radius: a.radius,
            push: a.push,
            episodes: a.episodes,
            label: a.label,
            out: a.out,
            seed: a.seed,
            pool: a.pool.into(),
            common: a.common.into(),
        }
    }
}

impl From<PlotTrajectoriesArgs> for lib::dataset::figure::PlotTrajectoriesOptions {
    fn from(a: PlotTrajectoriesArgs) -> Self {
        Self {
            dataset: a.dataset,
            out: a.out,
            demos: a.demos,
            force: a.force,
        }
    }
}

impl From<BenchRenderArgs> for lib::bench::render::BenchRenderOptions {
    fn from(a: BenchRenderArgs) -> Self {
        Self {
            episodes: a.episodes,
            repeats: a.repeats,
            save_png: a.save_png,
            common: a.common.into(),
        }
    }
}

impl From<BenchTrainArgs> for lib::bench::train::BenchTrainOptions {
    fn from(a: BenchTrainArgs) -> Self {
        Self {
            dataset: a.dataset,
            epochs: a.epochs,
            calls: a.calls,
            dp: a.dp.into(),
            policies: a.policies.into_iter().map(Into::into).collect(),
            common: a.common.into(),
        }
    }
}

impl From<BenchPoolArgs> for lib::bench::scaling::BenchPoolOptions {
    fn from(a: BenchPoolArgs) -> Self {
        Self {
            demos: a.demos,
            rollouts: a.rollouts,
            workers: a.workers,
            repeats: a.repeats,
            rss: a.rss,
            common: a.common.into(),
        }
    }
}

impl From<BenchGenerateArgs> for lib::bench::main_job::BenchGenerateOptions {
    fn from(a: BenchGenerateArgs) -> Self {
        Self {
            workers: a.workers,
            repeats: a.repeats,
            reference: !a.no_reference,
            reference_config: a.reference_config,
            sim_episodes: a.sim_episodes,
            common: a.common.into(),
        }
    }
}

impl From<BenchFieldArgs> for lib::bench::BenchFieldOptions {
    fn from(a: BenchFieldArgs) -> Self {
        Self {
            demos: a.demos,
            repeats: a.repeats,
            common: a.common.into(),
        }
    }
}

impl From<BenchPlanArgs> for lib::bench::BenchPlanOptions {
    fn from(a: BenchPlanArgs) -> Self {
        Self {
            count: a.count,
            common: a.common.into(),
        }
    }
}

impl From<BenchSimArgs> for lib::bench::BenchSimOptions {
    fn from(a: BenchSimArgs) -> Self {
        Self {
            episodes: a.episodes,
            repeats: a.repeats,
            common: a.common.into(),
        }
    }
}
