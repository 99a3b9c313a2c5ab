//! Flags of the service and fault commands: serve, submit, status, cancel, stress.

use super::RenderArgs;
use super::generate::Variant;
use clap::Args;
use std::path::PathBuf;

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
    /// Give shards to every worker even when there are more than cores (by default one worker
    /// a core takes shards and the others stand by as spares for a lost one).
    #[arg(long)]
    pub oversubscribe: bool,
    /// Camera images, for jobs whose configuration records them.
    #[command(flatten)]
    pub render: RenderArgs,
    /// Let the owner's group use the daemon: state dir 0750 and socket 0660 (default: the owner
    /// only, 0700 and 0600).
    #[arg(long)]
    pub group_access: bool,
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

/// `vfaug stress`.
#[derive(Debug, Args)]
pub struct StressArgs {
    /// How long to keep injecting (e.g. 60s, 5m, 1h); at least one round of each kind runs.
    #[arg(long, default_value = "60s", value_parser = super::parse_duration)]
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
    /// No progress on stderr: no progress bar, no progress lines (the results are unchanged).
    #[arg(short, long)]
    pub quiet: bool,
}
