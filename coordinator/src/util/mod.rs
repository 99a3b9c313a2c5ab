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

/// What a command starts from, resolved once from its flags by the binary's resolve step
/// (`bin/vfaug/flags/resolve.rs`): the configuration loaded and validated, the run seed with its
/// default applied, and whether progress goes to stderr. The library's commands read these and
/// never resolve them again.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The configuration: `--config`, else a command's own source (the demo file of
    /// `augment`), else the built-in one.
    pub cfg: vfaug_protocol::Config,
    /// The run seed: `--seed`, else the default of the configuration's source (`run.seed`,
    /// or the seed a demo file was planned with).
    pub seed: u64,
    /// No progress on stderr (no bar, no progress lines).
    pub quiet: bool,
}

impl Default for Run {
    /// The built-in configuration, its seed, progress shown.
    fn default() -> Self {
        let cfg = vfaug_protocol::Config::default();
        Self {
            seed: cfg.run.seed,
            cfg,
            quiet: false,
        }
    }
}

/// Loads the configuration file if one is given, else the built-in default.
pub fn load_config(path: Option<&std::path::Path>) -> crate::Result<vfaug_protocol::Config> {
    Ok(vfaug_protocol::Config::load_or_default(path)?)
}
