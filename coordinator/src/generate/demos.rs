//! `vfaug demos`: plan demonstrations, execute them in physics, keep the successful ones.

use crate::exec::{ExecStats, Executor, Target};
use vfaug_protocol::Config;
use vfaug_protocol::episodes::{Episode, EpisodeSet};
use vfaug_worker::job::JobKind;

/// Plans and executes demos of the run `seed` in id order on `exec`. `on_kept` sees each kept
/// demonstration as it is merged, in order (the dataset streams them while the rest run).
pub fn build_demo_set(
    cfg: &Config,
    exec: &mut dyn Executor,
    seed: u64,
    target: Target,
    random_start: bool,
    mut on_kept: impl FnMut(&Episode) -> crate::Result<()>,
    mut on_done: impl FnMut(),
) -> crate::Result<(EpisodeSet, ExecStats, Vec<f64>)> {
    let mut set = EpisodeSet {
        config_toml: cfg.to_toml_string(),
        seed,
        attempted: 0,
        rejected: Vec::new(),
        episodes: Vec::new(),
    };
    let mut plan_ms = Vec::new();
    let kind = JobKind::Demos { random_start };
    let stats = exec.run(cfg, seed, &kind, target, &mut |r| {
        plan_ms.push(r.plan_ms);
        set.attempted += 1;
        match r.outcome {
            Ok(ep) => {
                on_kept(&ep)?;
                set.episodes.push(ep)
            }
            Err(reason) => set.rejected.push((r.id, reason)),
        }
        on_done();
        Ok(())
    })?;
    Ok((set, stats, plan_ms))
}
