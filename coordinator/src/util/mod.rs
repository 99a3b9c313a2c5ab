//! Layer 0: helpers every other layer uses and that know nothing of vfaug's pipeline: atomic
//! output, hashing, statistics, progress bars, plot fonts and the machine's CPU time.

pub mod cpu;
pub mod hash;
pub mod output;
pub mod plot;
pub mod progress;
pub mod report;
pub mod signal;
pub mod stats;

/// Options every command shares.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Common {
    /// TOML configuration file (default: the built-in configuration).
    pub config: Option<std::path::PathBuf>,
    /// No progress bar.
    pub quiet: bool,
}

/// Loads the configuration file if one is given, else the built-in default.
pub fn load_config(path: Option<&std::path::Path>) -> crate::Result<vfaug_protocol::Config> {
    Ok(vfaug_protocol::Config::load_or_default(path)?)
}
