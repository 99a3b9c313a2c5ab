//! Command-line definitions (clap).

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// vfaug: velocity-field data augmentation for robot imitation learning.
#[derive(Debug, Parser)]
#[command(name = "vfaug", version, about)]
pub struct Cli {
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// Options every command shares.
#[derive(Debug, Args, Clone)]
pub struct Common {
    /// TOML configuration file (default: the built-in configuration).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Print a JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Where the work runs.
#[derive(Debug, Args, Clone)]
pub struct PoolArgs {
    /// Worker processes (default: the number of cores).
    #[arg(long, value_name = "N", conflicts_with = "in_process")]
    pub workers: Option<usize>,
    /// Run the same code in this process, without workers (the reference for determinism).
    #[arg(long)]
    pub in_process: bool,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run scripted grasp episodes on randomized cube poses and report grasp quality.
    Sim(SimArgs),
    /// Plan motion-planned demonstrations and execute them in physics.
    Demos(DemosArgs),
    /// Velocity-field rollouts from perturbed starts around demonstrations.
    Augment(AugmentArgs),
    /// Build a dataset from the built-in (or given) configuration: the main job.
    Generate(GenerateArgs),
    /// Merge shard directories into the dataset an unsharded `generate` writes.
    Merge(MergeArgs),
    /// Re-check the checksums and completeness of a dataset, episode file or shard directory.
    Verify(VerifyArgs),
    /// Run the generation service: a warm worker pool and a persistent job queue.
    Serve(ServeArgs),
    /// Queue a job with a running `vfaug serve`.
    Submit(SubmitArgs),
    /// Jobs of a running `vfaug serve`: state, progress, results.
    Status(StatusArgs),
    /// Cancel a queued or running job.
    Cancel(CancelArgs),
    /// Summarise and validate a dataset file (non-zero exit on a bad file).
    Inspect(InspectArgs),
    /// Export a dataset as LeRobot v3.0 (parquet) or Diffusion Policy's zarr replay buffer.
    Export(ExportArgs),
    /// Train a policy on a dataset.
    Train(TrainArgs),
    /// Evaluate a policy (or the scripted/field reference controller) under cube re-placement.
    Eval(EvalArgs),
    /// Datasets → policies → Table I, in one command.
    Reproduce(ReproduceArgs),
    /// Stress the worker pool: random worker SIGKILL/SIGSTOP/SIGCONT, slow consumers and
    /// service restarts, every output checked against a fault-free reference.
    Stress(StressArgs),
    /// Stress a policy: success over perturbation step × size (cube re-placement distance, and
    /// an optional end-effector push), with a heat map.
    StressPolicy(StressPolicyArgs),
    /// Figures.
    Plot {
        /// Which figure.
        #[command(subcommand)]
        what: PlotCommand,
    },
    /// Benchmarks (ratios measured in one run).
    Bench {
        /// What to benchmark.
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Print the built-in default configuration as TOML.
    DefaultConfig,
}

/// `vfaug sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Number of episodes.
    #[arg(long, default_value_t = 100)]
    pub episodes: u64,
    /// Run seed (default: the config's `run.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug demos`.
#[derive(Debug, Args)]
pub struct DemosArgs {
    /// Demonstrations to plan (the failed ones are counted and reported, not kept).
    #[arg(long, default_value_t = 200)]
    pub count: u64,
    /// Start each demo from a pose uniform in the workspace (the "rnd" baseline).
    #[arg(long)]
    pub random_start: bool,
    /// Run seed (default: the config's `run.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output file.
    #[arg(long, default_value = "out/demos.bin")]
    pub out: PathBuf,
    /// Replace the output file if it exists.
    #[arg(long)]
    pub force: bool,
    /// Worker pool options.
    #[command(flatten)]
    pub pool: PoolArgs,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug augment`.
#[derive(Debug, Args)]
pub struct AugmentArgs {
    /// Demonstration file written by `vfaug demos`.
    #[arg(long, value_name = "FILE")]
    pub demos: PathBuf,
    /// Rollouts attempted around each demonstration (failed ones are counted, not kept).
    #[arg(long, value_name = "K")]
    pub per_demo: Option<u32>,
    /// Rollouts to keep in all, attempted in canonical order (demo i mod n, k = i / n).
    #[arg(long, value_name = "M")]
    pub total: Option<u64>,
    /// Run seed (default: the demo file's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output dataset file (demonstrations + kept rollouts).
    #[arg(long, default_value = "out/augmented.mcap")]
    pub out: PathBuf,
    /// Replace the output file if it exists.
    #[arg(long)]
    pub force: bool,
    /// Worker pool options.
    #[command(flatten)]
    pub pool: PoolArgs,
    /// Shared options (`--config` overrides the configuration stored in the demo file).
    #[command(flatten)]
    pub common: Common,
}

/// The paper's datasets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Variant {
    /// 200 planned demonstrations from the home pose.
    WoAug,
    /// The same 200 demonstrations + 500 velocity-field rollouts.
    WAug,
    /// 700 planned demonstrations from random starts.
    Rnd,
}

impl Variant {
    /// The name used in summaries.
    pub fn name(self) -> &'static str {
        match self {
            Self::WoAug => "w/o aug",
            Self::WAug => "w/ aug",
            Self::Rnd => "rnd",
        }
    }
}

/// `vfaug generate`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Which dataset.
    #[arg(long, value_enum, default_value_t = Variant::WAug)]
    pub variant: Variant,
    /// Run seed (default: the config's `run.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory (holds dataset.mcap and summary.json).
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Replace an existing dataset in the output directory.
    #[arg(long)]
    pub force: bool,
    /// Generate only this slice (0-based) of `--shard-count` into `--out` (a shard directory
    /// for `vfaug merge`). Default: from the scheduler's environment (SLURM_ARRAY_TASK_ID /
    /// SLURM_ARRAY_TASK_COUNT, or JOB_COMPLETION_INDEX / VFAUG_SHARD_COUNT), else unsharded.
    #[arg(long, value_name = "I")]
    pub shard_index: Option<u64>,
    /// Number of shards the run is split into.
    #[arg(long, value_name = "N")]
    pub shard_count: Option<u64>,
    /// Worker pool options.
    #[command(flatten)]
    pub pool: PoolArgs,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug merge`.
#[derive(Debug, Args)]
pub struct MergeArgs {
    /// Shard directories (from `vfaug generate --shard-index I --shard-count N`), any order.
    #[arg(required = true, value_name = "SHARD_DIR")]
    pub shards: Vec<PathBuf>,
    /// Output directory (dataset.mcap and summary.json, as `vfaug generate` writes them).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Replace an existing dataset in the output directory.
    #[arg(long)]
    pub force: bool,
    /// Where items run should the shards hold too few successes (rarely needed).
    #[command(flatten)]
    pub pool: PoolArgs,
    /// Print a JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `vfaug verify`.
#[derive(Debug, Args)]
pub struct VerifyArgs {
    /// A dataset (`.mcap`) or episode file, a shard directory, or an output directory holding
    /// `dataset.mcap` (and `summary.json`).
    pub path: PathBuf,
    /// Print a JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
}

/// `vfaug serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// The queue's directory (default: $XDG_STATE_HOME/vfaug, else ~/.local/state/vfaug).
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// Worker processes of the warm pool (default: the number of cores).
    #[arg(long, value_name = "N")]
    pub workers: Option<usize>,
    /// Items per committed unit: what a crash can lose, and how often the daemon commits.
    #[arg(long, value_name = "K", default_value_t = 32)]
    pub unit_items: u64,
}

/// `vfaug submit`.
#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// The job: a configuration file, as `vfaug generate --config` takes.
    #[arg(value_name = "JOB.toml")]
    pub job: PathBuf,
    /// Which dataset.
    #[arg(long, value_enum, default_value_t = Variant::WAug)]
    pub variant: Variant,
    /// Run seed (default: the configuration's `run.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// The daemon's state directory.
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// Print the response as JSON (last line of stdout).
    #[arg(long)]
    pub json: bool,
}

/// `vfaug status`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// One job (default: all).
    pub job: Option<String>,
    /// The daemon's state directory.
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// Print the response as JSON (last line of stdout).
    #[arg(long)]
    pub json: bool,
}

/// `vfaug cancel`.
#[derive(Debug, Args)]
pub struct CancelArgs {
    /// The job to cancel.
    pub job: String,
    /// The daemon's state directory.
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// Print the response as JSON (last line of stdout).
    #[arg(long)]
    pub json: bool,
}

/// `vfaug inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The dataset (MCAP) or demo file.
    pub file: PathBuf,
    /// Print a JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
}

/// Formats of `vfaug export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// LeRobot v3.0: meta/*.json, meta/*.parquet, data/chunk-XXX/file-XXX.parquet.
    Lerobot,
    /// Diffusion Policy's zarr v2 replay buffer: data/<key>, meta/episode_ends.
    Zarr,
}

/// `vfaug export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The dataset (MCAP from generate/augment).
    #[arg(long, value_name = "FILE")]
    pub dataset: PathBuf,
    /// Output format.
    #[arg(long, value_enum)]
    pub format: ExportFormat,
    /// Output directory (written under a temporary name, renamed when complete).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Replace the output directory if it exists.
    #[arg(long)]
    pub force: bool,
    /// Print a JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
}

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
    /// Passes over the data (default: 40 for the MLP, 15 for the Diffusion Policy).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Seed of initialisation and shuffling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Observations the policy conditions on (default: 1 for the MLP, 2 for the Diffusion Policy).
    #[arg(long)]
    pub obs_horizon: Option<usize>,
    /// Replace an existing checkpoint.
    #[arg(long)]
    pub force: bool,
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// A policy class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PolicyClass {
    /// MLP behaviour cloning.
    Mlp,
    /// Diffusion Policy.
    Dp,
}

impl PolicyClass {
    /// Its name in checkpoints and results ("mlp", "dp").
    pub fn name(self) -> &'static str {
        match self {
            Self::Mlp => "mlp",
            Self::Dp => "dp",
        }
    }

    /// Default training epochs.
    pub fn default_epochs(self) -> usize {
        match self {
            Self::Mlp => 40,
            Self::Dp => 15,
        }
    }
}

/// `vfaug eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Checkpoint directory, or `scripted` / `field` for the reference controllers.
    #[arg(long)]
    pub model: String,
    /// Control steps at which the cube is re-placed.
    #[arg(long, value_delimiter = ',', default_value = "0,30,70")]
    pub perturb_steps: Vec<u32>,
    /// Event triggers evaluated as well: `pre-grasp` (the end effector first within 2 cm of the
    /// pre-grasp pose), `grasp` (of the grasp pose), `closing` (the fingers start closing).
    #[arg(long, value_delimiter = ',')]
    pub triggers: Vec<String>,
    /// Episodes per step.
    #[arg(long, default_value_t = 100)]
    pub episodes: u64,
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
    /// Sampling study: really-perturbed episodes wanted per cell (default 100; 5 with --quick).
    #[arg(long)]
    pub min_perturbed: Option<u64>,
    /// Sampling study: episodes per cell at most (default 600 for MLP, 300 for DP).
    #[arg(long)]
    pub max_episodes: Option<u64>,
    /// Sampling study: skip the field ablations.
    #[arg(long)]
    pub no_ablations: bool,
    /// Output directory (datasets, models, results.json, table1.png).
    #[arg(long, default_value = "out/reproduce")]
    pub out: PathBuf,
    /// Episodes per cell (default 100; 20 with --quick).
    #[arg(long)]
    pub episodes: Option<u64>,
    /// MLP training epochs (default 40; 5 with --quick).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Diffusion Policy training epochs (default 15; 2 with --quick).
    #[arg(long)]
    pub dp_epochs: Option<usize>,
    /// Policy classes to train and evaluate (comma-separated).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [PolicyClass::Mlp, PolicyClass::Dp])]
    pub policies: Vec<PolicyClass>,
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

/// `vfaug stress`.
#[derive(Debug, Args)]
pub struct StressArgs {
    /// How long to keep injecting (e.g. 60s, 5m, 1h); at least one round of each kind runs.
    #[arg(long, default_value = "60s", value_parser = crate::faults::parse_duration)]
    pub duration: std::time::Duration,
    /// Worker processes (many on few cores is the point).
    #[arg(long, default_value_t = 8)]
    pub workers: usize,
    /// Mean time between injected faults (ms).
    #[arg(long, default_value_t = 40)]
    pub fault_interval_ms: u64,
    /// Faults injected in one round at most; then the round runs to its end undisturbed.
    #[arg(long, default_value_t = 60)]
    pub faults_per_round: u64,
    /// The pool's hang timeout (ms): a worker silent this long is killed and its shards redone.
    #[arg(long, default_value_t = 1500)]
    pub hang_timeout_ms: u64,
    /// Run seed of the dataset (and of the fault schedule).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The dataset's configuration (default: 4 demos, 24 rollouts, no scene topics).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// End with a JSON summary line (`faults_injected`, `redispatched`, `verified`, ...).
    #[arg(long)]
    pub json: bool,
    /// Only the summary.
    #[arg(short, long)]
    pub quiet: bool,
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
}

/// `vfaug plot ...`.
#[derive(Debug, Subcommand)]
pub enum PlotCommand {
    /// Fig. 1: demonstration (blue) and field-rollout (red) end-effector paths.
    Trajectories(PlotTrajectoriesArgs),
}

/// `vfaug plot trajectories`.
#[derive(Debug, Args)]
pub struct PlotTrajectoriesArgs {
    /// Dataset file (from `vfaug generate` or `vfaug augment`).
    #[arg(long, value_name = "FILE")]
    pub dataset: PathBuf,
    /// Output PNG file.
    #[arg(long, default_value = "fig1.png")]
    pub out: PathBuf,
    /// Demonstrations shown (the first N, with all their rollouts).
    #[arg(long, default_value_t = 6)]
    pub demos: usize,
    /// Replace an existing output file.
    #[arg(long)]
    pub force: bool,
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
    /// Cost of rendering the camera observations (both cameras) against a control step.
    Render(BenchRenderArgs),
    /// Training time per epoch and inference time of the MLP and the Diffusion Policy.
    Train(BenchTrainArgs),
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
    #[arg(long, default_value_t = 3)]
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
