//! Walking the phases that need more than parts fed in order: the on-policy rounds (each
//! round's learner trains on the rounds before) and the top-up a merge runs when the shards'
//! planned items hold too few successes.

use crate::dataset::mcap::DatasetWriter;
use crate::exec::{Executor, Target};
use crate::generate::part::{Part, PhaseWalk};
use crate::generate::plan::PhaseKind;
use crate::generate::sampling::{Round, on_policy_round};
use std::path::Path;
use vfaug_protocol::Config;
use vfaug_protocol::episodes::Episode;
use vfaug_worker::job::JobKind;

/// How a walk of on-policy rounds gets one round's part: called with the round's first item
/// and the computation of the round.
pub type RoundUnit<'a> =
    dyn FnMut(u64, &mut dyn FnMut() -> crate::Result<Part>) -> crate::Result<Part> + 'a;

/// Runs the on-policy rounds `walk` still needs, round by round, writing their episodes to
/// `out`. `unit` gets each round's first item and the computation of that round and returns the
/// round's part (`serve` replays a round it committed before instead of computing it). The
/// learners are intermediate: trained under `workdir`, which is removed at the end, also on
/// failure. Returns the log entries of the rounds computed.
#[allow(clippy::too_many_arguments)]
pub fn walk_on_policy(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    demos: &[Episode],
    walk: &mut PhaseWalk,
    out: &mut DatasetWriter,
    workdir: &Path,
    quiet: bool,
    unit: &mut RoundUnit<'_>,
) -> crate::Result<Vec<serde_json::Value>> {
    let PhaseKind::OnPolicy { round_size } = walk.spec().kind else {
        crate::bail!("{} is not an on-policy phase", walk.spec().name());
    };
    crate::ensure!(
        walk.retains(),
        "an on-policy walk keeps its rounds (the learners' data)"
    );
    let _scratch = crate::util::output::RemoveDirOnDrop(workdir.to_path_buf());
    let kind = walk.spec().kind(demos);
    let mut log = Vec::new();
    while !walk.done() {
        let start = walk.next_item();
        let round = Round {
            start,
            end: (start + round_size).min(walk.spec().want),
            size: round_size,
        };
        let part = {
            let have = &walk.kept;
            let mut compute = || {
                let (p, entry) =
                    on_policy_round(cfg, exec, seed, demos, have, round, workdir, quiet)?;
                log.push(entry);
                Ok(p)
            };
            unit(start, &mut compute)?
        };
        walk.feed(&part, &kind, out)?;
    }
    Ok(log)
}

/// Items a merge computes at a time when the shards hold too few successes.
const TOP_UP_CHUNK: u64 = 16;

/// Continues `walk` on `exec` past the parts it was fed until its target is met; returns the
/// items computed.
pub fn top_up(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    kind: &JobKind,
    walk: &mut PhaseWalk,
    out: &mut DatasetWriter,
) -> crate::Result<u64> {
    let mut computed = 0;
    while !walk.done() {
        let start = walk.next_item();
        let end = (start + TOP_UP_CHUNK).min(walk.spec().limit);
        let (part, _) = Part::compute(
            cfg,
            exec,
            seed,
            kind,
            Target::Range { start, end },
            &mut |_| {},
        )?;
        computed += end - start;
        walk.feed(&part, kind, out)?;
    }
    Ok(computed)
}
