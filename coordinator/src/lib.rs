//! vfaug's coordinator library: everything the `vfaug` binary does, in layers that only use the
//! layers below them (`tests/tests/coordinator_layers.rs` checks it):
//!
//! | layer | modules | for |
//! |---|---|---|
//! | 0 | [`error`], [`util`] | errors, statistics, hashing, atomic output, progress, plot fonts |
//! | 1 | [`exec`] | executors: in-process, the iceoryx2 worker pool |
//! | 2 | [`dataset`] | the MCAP dataset, Foxglove messages, exports, inspect |
//! | 3 | [`train`] | training and evaluating policies |
//! | 4 | [`generate`] | the plan of a run, demos, rollouts, sampling, the summary |
//! | 5 | [`shard`] | shards, merge, verify |
//! | 6 | [`serve`] | the generation service |
//! | 7 | [`studies`], [`faults`] | Table I and the studies, fault injection |
//! | 8 | [`commands`] | the `vfaug` commands, one file a command, named as the command |
//!
//! The binary (`src/bin/vfaug`) resolves the flags into the commands' options once and prints
//! what they report; no library function takes a command-line type.

pub mod commands;
pub mod dataset;
pub mod error;
pub mod exec;
pub mod faults;
pub mod generate;
pub mod serve;
pub mod shard;
pub mod studies;
pub mod train;
pub mod util;

pub use error::{Context, EXIT_CONFIG, Error, Result};
