//! The `vfaug` command line: each subcommand is a function here, `main.rs` only parses and maps
//! errors to exit codes.

pub mod bench;
pub mod cli;
pub mod dataset;
pub mod exec;
pub mod faults;
pub mod generate;
pub mod serve;
pub mod shard;
pub mod studies;
pub mod train;
pub mod util;

use anyhow::Context;
use std::path::Path;
use vfaug_protocol::Config;

/// Exit code for configuration errors (bad file, bad value, unknown field).
pub const EXIT_CONFIG: i32 = 2;

/// Loads the configuration file if one is given, else the built-in default. Errors keep their
/// `ConfigError` type so `main` can map them to [`EXIT_CONFIG`].
pub fn load_config(path: Option<&Path>) -> anyhow::Result<Config> {
    Ok(Config::load_or_default(path)?)
}

/// Prints one JSON object as the last line of stdout.
pub fn print_json(value: &serde_json::Value) -> anyhow::Result<()> {
    let line = serde_json::to_string(value).context("encoding the JSON summary")?;
    println!("{line}");
    Ok(())
}
