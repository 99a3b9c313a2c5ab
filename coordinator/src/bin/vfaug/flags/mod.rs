//! The command line (clap): the flags, and the resolve step that turns them into the library's
//! options (`resolve.rs`), in this one place. No library module sees a type of this folder.

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

mod resolve;
pub use resolve::Resolve;
mod generate;
mod policy;
mod service;

pub use generate::*;
pub use policy::*;
pub use service::*;

/// `vfaug -V` (and the manual page's header): the release and the commit it was built from.
pub const SHORT_VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("VFAUG_COMMIT"),
    ")"
);

/// `vfaug --version`: the release and the commit it was built from (`build.rs`), then the
/// versions a deployment must match: the pool's wire protocol (coordinator and workers), the
/// dataset format and the observation/action layout (readers of the files).
pub fn version() -> &'static str {
    static V: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
        use vfaug_coordinator::dataset::schema::{DATASET_VERSION, OLDEST_DATASET_VERSION};
        format!(
            "{SHORT_VERSION}\nwire protocol {}\ndataset format {DATASET_VERSION} (reads \
             {OLDEST_DATASET_VERSION} to {DATASET_VERSION})\nobservation/action layout {}",
            vfaug_protocol::wire::WIRE_VERSION,
            vfaug_protocol::layout::LAYOUT_VERSION,
        )
    });
    V.as_str()
}

/// vfaug: velocity-field data augmentation for robot imitation learning.
#[derive(Debug, Parser)]
#[command(name = "vfaug", version = SHORT_VERSION, long_version = version(), about)]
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
    /// No progress on stderr: no progress bar, no progress lines (the results are unchanged).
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
    /// Give shards to every worker even when there are more than cores (by default one worker
    /// a core takes shards and the others stand by as spares for a lost one).
    #[arg(long, conflicts_with = "in_process")]
    pub oversubscribe: bool,
}

/// Camera images, on the commands that write a dataset (`eval`, `demos` and `stress-policy`
/// render none, and would take the flag without effect).
#[derive(Debug, Args, Clone)]
pub struct RenderArgs {
    /// Threads that render camera images, when the configuration records them (default: one a
    /// worker; in-process, one a core; never more than the cores). The file is the same for
    /// any count.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub render_threads: Option<u32>,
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
    /// Export a dataset as LeRobot v3.0 (parquet), Diffusion Policy's zarr replay buffer or robomimic's HDF5 file.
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
    /// Print the built-in default configuration as TOML, a starting point for `--config`
    /// (`--commented`: with every field's meaning, range and default).
    DefaultConfig(DefaultConfigArgs),
    /// Remove what killed runs left behind: shared-memory and iceoryx2 files of runs whose
    /// coordinator is dead, and (in the given folders) temporaries of dead writers.
    Clean(CleanArgs),
    /// Print a shell completion script (e.g. `vfaug completions bash > /etc/bash_completion.d/vfaug`).
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print the manual page (roff; e.g. `vfaug man > /usr/local/share/man/man1/vfaug.1`).
    Man,
}

/// Parses `60s`, `5m`, `1h`, `90` (seconds) or `250ms`.
pub(crate) fn parse_duration(s: &str) -> Result<std::time::Duration, String> {
    let s = s.trim();
    let (num, unit) = match s.find(|c: char| !c.is_ascii_digit() && c != '.') {
        Some(i) => s.split_at(i),
        None => (s, "s"),
    };
    let v: f64 = num
        .parse()
        .map_err(|_| format!("`{s}`: expected a duration such as 60s, 5m or 1h"))?;
    let secs = match unit {
        "ms" => v / 1e3,
        "s" | "" => v,
        "m" | "min" => v * 60.0,
        "h" => v * 3600.0,
        u => return Err(format!("`{s}`: unknown unit `{u}` (use ms, s, m or h)")),
    };
    if !(secs.is_finite() && secs > 0.0) {
        return Err(format!("`{s}`: the duration must be positive"));
    }
    Ok(std::time::Duration::from_secs_f64(secs))
}

impl Command {
    /// Whether the command was asked for a JSON summary (`--json`).
    pub fn json(&self) -> bool {
        match self {
            Command::Sim(a) => a.common.json,
            Command::Demos(a) => a.common.json,
            Command::Augment(a) => a.common.json,
            Command::Generate(a) => a.common.json,
            Command::Merge(a) => a.json,
            Command::Verify(a) => a.json,
            Command::Clean(a) => a.json,
            Command::Serve(_)
            | Command::DefaultConfig(_)
            | Command::Completions { .. }
            | Command::Man
            | Command::Plot { .. } => false,
            Command::Submit(a) => a.json,
            Command::Status(a) => a.json,
            Command::Cancel(a) => a.json,
            Command::Inspect(a) => a.json,
            Command::Export(a) => a.json,
            Command::Train(a) => a.common.json,
            Command::Eval(a) => a.common.json,
            Command::Reproduce(a) => a.common.json,
            Command::Stress(a) => a.json,
            Command::StressPolicy(a) => a.common.json,
            Command::Bench { what } => match what {
                BenchCommand::Sim(a) => a.common.json,
                BenchCommand::Plan(a) => a.common.json,
                BenchCommand::Field(a) => a.common.json,
                BenchCommand::Pool(a) => a.common.json,
                BenchCommand::Generate(a) => a.common.json,
                BenchCommand::Render(a) => a.common.json,
                BenchCommand::Train(a) => a.common.json,
            },
        }
    }
}

/// `vfaug default-config`.
#[derive(Debug, Args)]
pub struct DefaultConfigArgs {
    /// With every field's meaning, unit, accepted values and default as comments (the same
    /// configuration: it parses to the built-in one).
    #[arg(long, conflicts_with = "markdown")]
    pub commented: bool,
    /// The configuration reference as Markdown (docs/config.md).
    #[arg(long)]
    pub markdown: bool,
}
