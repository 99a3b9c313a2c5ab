//! Layer 8: the `vfaug` commands, one file a command, named as the command (`vfaug generate` →
//! [`generate`], `vfaug bench pool` → [`bench::pool`]). Each holds the command's options (the
//! binary's resolve step fills them) and its `run`: the inputs it checks, the library calls it
//! makes, and the lines and JSON summary it reports. The work itself lives in the layers below.

pub mod augment;
pub mod bench;
pub mod cancel;
pub mod clean;
pub mod demos;
pub mod eval;
pub mod export;
pub mod generate;
pub mod inspect;
pub mod merge;
pub mod plot;
pub mod reproduce;
pub mod serve;
pub mod sim;
pub mod status;
pub mod stress;
pub mod stress_policy;
pub mod submit;
pub mod train;
pub mod verify;
