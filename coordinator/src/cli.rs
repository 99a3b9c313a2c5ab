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

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run scripted grasp episodes on randomized cube poses and report grasp quality.
    Sim(SimArgs),
    /// Plan motion-planned demonstrations and execute them in physics.
    Demos(DemosArgs),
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
    /// Shared options.
    #[command(flatten)]
    pub common: Common,
}

/// `vfaug bench ...`.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Scripted episodes through the environment vs. bare `PhysicsPipeline::step` on the same scene.
    Sim(BenchSimArgs),
    /// Planning time per demonstration (median, p95), both start modes.
    Plan(BenchPlanArgs),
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
