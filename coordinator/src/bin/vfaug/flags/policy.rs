//! Flags of the policy commands: train, eval, reproduce, stress-policy, bench.

use super::{Common, PoolArgs, RenderArgs};
use clap::{Args, Subcommand};
use std::path::PathBuf;

/// `vfaug train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Dataset file (MCAP from generate/augment, or a demo file).
    #[arg(long, value_name = "FILE")]
    pub dataset: PathBuf,
    /// Policy class: `mlp` or `dp` (Diffusion Policy).
    #[arg(long, value_enum, default_value_t = PolicyClass::Mlp)]
    pub policy: PolicyClass,
    /// Output directory (model.safetensors + policy.json).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Passes over the data, instead of a step budget (each dataset then gets its own steps).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Optimizer steps in all: the budget arms of one comparison share whatever their data
    /// size (the last pass over the data is cut short) [default: Table I's, 10000 for the MLP,
    /// 15000 for the Diffusion Policy].
    #[arg(long, conflicts_with = "epochs")]
    pub steps: Option<usize>,
    /// Seed of initialisation and shuffling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Observations the policy conditions on (default: 1 for the MLP, 2 for the Diffusion Policy).
    #[arg(long)]
    pub obs_horizon: Option<usize>,
    /// Diffusion Policy: also save the EMA weights after these optimizer steps, each to
    /// `OUT/snapshots/STEP/` (a learning curve from one run, mid-schedule).
    #[arg(long, value_name = "STEP,...", value_delimiter = ',')]
    pub snapshot_at: Vec<usize>,
    /// Peak learning rate of the cosine schedule [default: 1e-3 for both classes].
    #[arg(long)]
    pub lr: Option<f64>,
    /// Replace an existing checkpoint.
    #[arg(long)]
    pub force: bool,
    /// Diffusion Policy choices.
    #[command(flatten)]
    pub dp: DpArgs,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// Diffusion Policy choices (`docs/policies.md` has the learning curves behind the defaults).
#[derive(Debug, Clone, Copy, Args)]
pub struct DpArgs {
    /// Diffusion Policy denoiser: `resmlp` (residual MLP with FiLM) or `unet` (the paper's 1-D
    /// temporal U-Net) [default: the library's, see docs/policies.md].
    #[arg(long, value_enum)]
    pub denoiser: Option<Denoiser>,
    /// Diffusion Policy: actions of each 16-action chunk executed before planning again
    /// [default: 1].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=16))]
    pub action_horizon: Option<u64>,
    /// Diffusion Policy: share of training windows whose observation history holds a cube
    /// re-placement, in [0, 1] [default: the library's].
    #[arg(long)]
    pub history_jump: Option<f64>,
    /// Diffusion Policy: when the cube moves this much more (m) in one step than the end
    /// effector, drop the queued actions and the history and plan from the current observation
    /// [default: 0, never].
    #[arg(long, value_name = "METRES")]
    pub replan_jump: Option<f32>,
}

/// A Diffusion Policy denoiser.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Denoiser {
    /// The paper's 1-D temporal convolution U-Net.
    Unet,
    /// A residual MLP over the flattened chunk, FiLM-conditioned.
    Resmlp,
}

/// A policy class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PolicyClass {
    /// MLP behaviour cloning.
    Mlp,
    /// Diffusion Policy.
    Dp,
}

/// `vfaug eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Checkpoint directory, or `scripted` / `field` for the reference controllers.
    #[arg(long)]
    pub model: String,
    /// Control steps at which the cube is re-placed (`--perturb-steps` with no value: none,
    /// only the `--triggers`).
    #[arg(long, value_delimiter = ',', default_value = "0,30,70", num_args = 0..)]
    pub perturb_steps: Vec<u32>,
    /// Event triggers evaluated as well: `pre-grasp` (the end effector first within 2 cm of the
    /// pre-grasp pose), `grasp` (of the grasp pose), `closing` (the fingers start closing); the
    /// primary metric (docs/protocol.md). `--triggers` with no value: none, only the
    /// `--perturb-steps`.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "pre-grasp,grasp,closing",
        num_args = 0..
    )]
    pub triggers: Vec<String>,
    /// Episodes per step.
    #[arg(long, default_value_t = 100)]
    pub episodes: u64,
    /// Seed (default: the config's `run.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Also list every episode's outcome in the JSON summary (`per_episode` of each cell:
    /// index, success, perturbed, phase, fired_at), in episode order.
    #[arg(long)]
    pub per_episode: bool,
    /// Also write every episode's observations and actions, a control step at a time, into
    /// DIR (absent or empty): `<trigger>.jsonl` per cell, one line an episode, and
    /// `layout.json` with the field names. The episodes run in this process, one at a time;
    /// the outcomes are those of the untraced evaluation.
    #[arg(long, value_name = "DIR", conflicts_with = "workers")]
    pub trace: Option<std::path::PathBuf>,
    /// Diffusion Policy: actions of each 16-action chunk executed before planning again,
    /// instead of the checkpoint's (evaluated on a temporary copy; the checkpoint is unchanged).
    #[arg(long)]
    pub action_horizon: Option<u64>,
    /// Worker pool options.
    #[command(flatten)]
    pub pool: PoolArgs,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Which study: the paper's Table I, or the sampling-strategy study (equal-budget table,
    /// data-efficiency curve, field ablations).
    #[arg(long, value_enum, default_value_t = Study::Table1)]
    pub study: Study,
    /// A small smoke version (small datasets, few epochs and episodes).
    #[arg(long)]
    pub quick: bool,
    /// Really-perturbed episodes wanted per cell: the training seeds of an arm hold them
    /// together (default 300 for MLP, 100 for DP; a single model's cell, as in the sampling
    /// study's curve, 300); 5 with --quick.
    #[arg(long)]
    pub min_perturbed: Option<u64>,
    /// Episodes per cell and training seed at most (default 600 for MLP, 300 for DP).
    #[arg(long)]
    pub max_episodes: Option<u64>,
    /// Sampling study: skip the field ablations.
    #[arg(long)]
    pub no_ablations: bool,
    /// Sampling study: the equal-budget arms a Diffusion Policy is trained on (comma-separated;
    /// default all). The MLP is trained on every arm.
    #[arg(long, value_delimiter = ',', value_parser = ["around", "uniform", "object", "on-policy", "rnd"])]
    pub dp_arms: Option<Vec<String>>,
    /// Table I: keep the models an earlier run left in `--out` where each was trained exactly
    /// as this run would train it (same dataset bytes, class, network, steps and seed; a
    /// Diffusion Policy's inference settings are updated in place), and train only the rest;
    /// a model trained differently is an error.
    #[arg(long)]
    pub reuse_models: bool,
    /// Output directory (datasets, models, results.json, table1.png).
    #[arg(long, default_value = "out/reproduce")]
    pub out: PathBuf,
    /// Episodes per cell and training seed, exactly (Table I: instead of running each cell to
    /// its really-perturbed budget; DP curve: default 50, 4 with --quick).
    #[arg(long)]
    pub episodes: Option<u64>,
    /// MLP training epochs instead of a step budget (each dataset then gets its own steps).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Diffusion Policy training epochs instead of a step budget.
    #[arg(long)]
    pub dp_epochs: Option<usize>,
    /// MLP optimizer steps, the same for every dataset or arm (default 10000; 150 with
    /// --quick, 40 for the quick sampling study). Takes the place
    /// of --epochs.
    #[arg(long, conflicts_with = "epochs")]
    pub steps: Option<usize>,
    /// Diffusion Policy optimizer steps, the same for every dataset or arm (default 15000; 40
    /// with --quick, 15 for the quick sampling study; the DP curve's length, default 5000, 16
    /// with --quick). Takes the place of --dp-epochs.
    #[arg(long, conflicts_with = "dp_epochs")]
    pub dp_steps: Option<usize>,
    /// Training seeds per policy and dataset (Table I) or equal-budget arm (sampling study);
    /// default 3, 1 with --quick. Each seed's cells and the pooled cells are reported.
    #[arg(long, value_name = "N")]
    pub seeds: Option<u64>,
    /// Policy classes to train and evaluate (comma-separated).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [PolicyClass::Mlp, PolicyClass::Dp])]
    pub policies: Vec<PolicyClass>,
    /// Seed (default: the config's `run.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker pool options.
    #[command(flatten)]
    pub pool: PoolArgs,
    /// Camera images.
    #[command(flatten)]
    pub render: RenderArgs,
    /// Diffusion Policy choices.
    #[command(flatten)]
    pub dp: DpArgs,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug stress-policy`.
#[derive(Debug, Args)]
pub struct StressPolicyArgs {
    /// The policy's checkpoint directory (or `scripted`, `field`).
    #[arg(long)]
    pub model: String,
    /// Perturbation steps as START:END:STEP (END inclusive), e.g. 0:100:10.
    #[arg(long, default_value = "0:100:10")]
    pub steps: String,
    /// Cube re-placement distances as START:END:COUNT (m, evenly spaced), e.g. 0.02:0.15:5.
    #[arg(long, default_value = "0.02:0.15:5")]
    pub radius: String,
    /// Also push the end effector this far (m) in a random direction at the perturbation.
    #[arg(long, default_value_t = 0.0)]
    pub push: f32,
    /// Episodes per cell.
    #[arg(long, default_value_t = 20)]
    pub episodes: u64,
    /// The policy's name in the plot's title (default: the checkpoint directory's name).
    #[arg(long)]
    pub label: Option<String>,
    /// Output directory (results.json, heatmap.png).
    #[arg(long, default_value = "out/stress-policy")]
    pub out: PathBuf,
    /// Seed (default: the config's `run.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker pool options.
    #[command(flatten)]
    pub pool: PoolArgs,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// The studies `vfaug reproduce` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Study {
    /// The paper's Table I: w/o aug, w/ aug, rnd × MLP, DP at t = 0, 30, 70.
    #[value(name = "table1")]
    Table1,
    /// Perturbation-sampling strategies at an equal budget, the data-efficiency curve and the
    /// field ablations, on really-perturbed episodes and event triggers.
    Sampling,
    /// The Diffusion Policy's learning curves: U-Net vs. residual-MLP denoiser, history jumps,
    /// action horizon 8 vs. 4 vs. 1 (`--dp-steps` is the curve's length).
    DpCurve,
}

/// `vfaug bench ...`.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Scripted episodes through the environment vs. bare `PhysicsPipeline::step` on the same scene.
    Sim(BenchSimArgs),
    /// Planning time per demonstration (median, p95), both start modes.
    Plan(BenchPlanArgs),
    /// Cost of one velocity-field evaluation as a fraction of one control step of physics.
    Field(BenchFieldArgs),
    /// Transitions/s in-process vs. on the pool with 1, 2, 4 workers; coordinator memory.
    Pool(BenchPoolArgs),
    /// The main job in-process and on the pool against the environment's control steps/s, and
    /// against replaying every rollout start.
    Generate(BenchGenerateArgs),
    /// Cost of rendering the camera observations (both cameras) against a control step.
    Render(BenchRenderArgs),
    /// Training time per epoch and inference time of the MLP and the Diffusion Policy.
    Train(BenchTrainArgs),
}

/// `vfaug bench generate`.
#[derive(Debug, Args)]
pub struct BenchGenerateArgs {
    /// Worker counts measured, each against the in-process run.
    #[arg(long, value_delimiter = ',', default_value = "2")]
    pub workers: Vec<usize>,
    /// Measurements of each side (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeats: u32,
    /// Leave out the replaying reference (in-process and on the first worker count).
    #[arg(long)]
    pub no_reference: bool,
    /// The reference's configuration (default: the measured one), e.g.
    /// deploy/configs/precise-physics.toml for the physics before the generation-speed work.
    #[arg(long, value_name = "FILE")]
    pub reference_config: Option<PathBuf>,
    /// Scripted episodes of each environment-rate measurement.
    #[arg(long, default_value_t = 30)]
    pub sim_episodes: u64,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug bench render`.
#[derive(Debug, Args)]
pub struct BenchRenderArgs {
    /// Scripted episodes whose states are rendered.
    #[arg(long, default_value_t = 5)]
    pub episodes: u64,
    /// Measurements (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeats: u32,
    /// Also write the scene and wrist frames of a grasp as PNG files into this directory.
    #[arg(long, value_name = "DIR")]
    pub save_png: Option<PathBuf>,
    /// Shared options (`[dataset.cameras]` sets the image size and depth).
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug bench train`.
#[derive(Debug, Args)]
pub struct BenchTrainArgs {
    /// Dataset to train on (default: the "w/ aug" dataset of the config, generated in-process).
    #[arg(long, value_name = "FILE")]
    pub dataset: Option<PathBuf>,
    /// Epochs timed per policy class (the median is reported).
    #[arg(long, default_value_t = 2)]
    pub epochs: usize,
    /// Inference calls timed per policy class (the median is reported).
    #[arg(long, default_value_t = 50)]
    pub calls: usize,
    /// Policy classes measured (comma-separated).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [PolicyClass::Mlp, PolicyClass::Dp])]
    pub policies: Vec<PolicyClass>,
    /// Diffusion Policy choices.
    #[command(flatten)]
    pub dp: DpArgs,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug bench pool`.
#[derive(Debug, Args)]
pub struct BenchPoolArgs {
    /// Demonstrations per measured run.
    #[arg(long, default_value_t = 40)]
    pub demos: u64,
    /// Rollouts per measured run.
    #[arg(long, default_value_t = 160)]
    pub rollouts: u64,
    /// Worker counts measured.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4")]
    pub workers: Vec<usize>,
    /// Measurements of each (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeats: u32,
    /// Also measure the coordinator's peak RSS generating 700 and 7,000 trajectories.
    #[arg(long)]
    pub rss: bool,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug bench field`.
#[derive(Debug, Args)]
pub struct BenchFieldArgs {
    /// Demonstrations (each gives one recorded rollout to replay).
    #[arg(long, default_value_t = 20)]
    pub demos: u64,
    /// Measurements (the median is reported).
    #[arg(long, default_value_t = 7)]
    pub repeats: u32,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug bench plan`.
#[derive(Debug, Args)]
pub struct BenchPlanArgs {
    /// Demonstrations planned per start mode.
    #[arg(long, default_value_t = 200)]
    pub count: u64,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug bench sim`.
#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// Episodes per measurement.
    #[arg(long, default_value_t = 50)]
    pub episodes: u64,
    /// Measurements of each side (the median is reported).
    #[arg(long, default_value_t = 7)]
    pub repeats: u32,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}
