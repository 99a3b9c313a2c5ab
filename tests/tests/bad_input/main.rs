//! The bad-input catalogue: one test per way of handing `vfaug` something wrong. Each asserts
//! (a) a non-zero exit, (b) an error on stderr naming the problem — the field, file or flag and
//! what was expected (the key words of the message) — and no panic, and (c) that nothing already
//! written is lost or clobbered: the test directory holds the same files with the same bytes
//! afterwards, and no half-written output or temporary remains. `docs/errors.md` lists every case
//! with the message users see.
//!
//! The stale-worker case (a worker of an earlier run still alive) is
//! `pool::concurrent_runs_and_leftover_workers_do_not_interfere`.
//!
//! One test binary (the fixtures are made once), a module per input family.

mod common;
mod config;
mod files;
mod outputs;
mod process;
