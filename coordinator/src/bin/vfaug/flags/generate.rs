//! Flags of the dataset commands: sim, demos, augment, generate, merge, verify, inspect,
//! export, plot.

use super::{Common, PoolArgs, RenderArgs};
use clap::{Args, Subcommand};
use std::path::PathBuf;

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
    /// Camera images.
    #[command(flatten)]
    pub render: RenderArgs,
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
    /// Camera images.
    #[command(flatten)]
    pub render: RenderArgs,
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
    /// Camera images (default: every core; merging is the one job on its node).
    #[command(flatten)]
    pub render: RenderArgs,
    /// Print a JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress on stderr: no progress bar, no progress lines (the results are unchanged).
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

/// `vfaug clean`.
#[derive(Debug, Args)]
pub struct CleanArgs {
    /// Output folders to sweep, with the folders below them, for temporaries of dead writers.
    pub dirs: Vec<PathBuf>,
    /// List what would be removed; remove nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Print a JSON summary as the last line of stdout.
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
    /// robomimic's HDF5 file (DIR/dataset.hdf5, or --out FILE.hdf5): data/demo_<i>/{obs,next_obs,actions,
    /// rewards,dones}, mask/{train,valid,demo,field,rnd}; the MCAP file is streamed.
    Robomimic,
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
    /// Output directory (for robomimic also a file ending in .hdf5 or .h5), written under a
    /// temporary name and renamed when complete.
    #[arg(long, value_name = "DIR|FILE")]
    pub out: PathBuf,
    /// Replace the output if it exists.
    #[arg(long)]
    pub force: bool,
    /// Print a JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress on stderr: no progress bar, no progress lines (the results are unchanged).
    #[arg(long, short)]
    pub quiet: bool,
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
