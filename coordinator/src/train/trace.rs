//! `vfaug eval --trace DIR`: the evaluation episodes with every control step's observation and
//! action, one JSON Lines file per cell, to see where a controller goes wrong (where a policy
//! stalls after a re-placement, what it does in the steps it has left).
//!
//! The episodes are the ones `vfaug eval` runs (the same draws, the same controller code, in one
//! thread of this process), so the outcomes are those of the untraced evaluation, episode for
//! episode.

use crate::Context;
use serde_json::json;
use std::path::Path;
use vfaug_protocol::Config;
use vfaug_protocol::layout::{Action, Observation};
use vfaug_worker::eval::{EvalOutcome, Perturbation, Trigger, eval_episode_watched};
use vfaug_worker::job::{Cache, EvalSpec};

/// The file of a cell's trace inside the trace directory.
pub fn file_name(trigger: Trigger) -> String {
    format!("{}.jsonl", trigger.name().replace('=', ""))
}

/// Checks that `dir` can take a trace without overwriting one: absent, or an empty directory.
pub fn check_dir(dir: &Path) -> crate::Result<()> {
    if dir.exists() {
        let mut entries = std::fs::read_dir(dir)
            .with_context(|| format!("{}: not a readable directory", dir.display()))?;
        crate::ensure_usage!(
            entries.next().is_none(),
            "{}: the directory is not empty (a trace is never written over; choose another)",
            dir.display()
        );
    }
    Ok(())
}

/// Runs the episodes of each trigger in this thread, writing `dir/<trigger>.jsonl` (one line an
/// episode: its outcome, `obs` and `actions` per control step) and `dir/layout.json` (the names
/// of the observation and action fields). Returns each trigger's outcomes in episode order.
pub fn evaluate_traced(
    cfg: &Config,
    seed: u64,
    controller: &EvalSpec,
    triggers: &[Trigger],
    episodes: u64,
    dir: &Path,
    pb: &indicatif::ProgressBar,
) -> crate::Result<Vec<(Trigger, Vec<EvalOutcome>)>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let names = |f: &[(&str, usize, usize)]| {
        f.iter()
            .map(|(n, o, l)| json!([n, o, l]))
            .collect::<Vec<_>>()
    };
    let layout = json!({
        "observation_fields": names(&Observation::FIELDS),
        "action_fields": names(&Action::FIELDS),
        "control_dt": cfg.task.control_dt(),
        "horizon": cfg.task.horizon,
        "seed": seed,
    });
    write(dir, "layout.json", format!("{layout:#}\n").as_bytes())?;
    let mut cache = Cache::with_starts(vfaug_worker::starts::Starts::none());
    let ctrl = cache.controller(controller)?;
    let mut env = vfaug_worker::CubeLiftEnv::new(&cfg.task);
    let mut cells = Vec::new();
    for &tr in triggers {
        let pert = Perturbation::on(tr);
        let mut outcomes = Vec::new();
        let mut text = String::new();
        for i in 0..episodes {
            let (mut obs, mut act) = (Vec::new(), Vec::new());
            let o = eval_episode_watched(cfg, &mut env, &ctrl, seed, &pert, i, |ob, a| {
                obs.push(ob.to_array().to_vec());
                act.push(a.to_array().to_vec());
            });
            outcomes.push(o);
            let line = json!({
                "trigger": tr.name(), "index": i, "success": o.success,
                "perturbed": o.perturbed, "phase": o.phase.name(), "fired_at": o.fired_at,
                "steps": o.steps, "obs": obs, "actions": act,
            });
            text.push_str(&line.to_string());
            text.push('\n');
            pb.inc(1);
        }
        write(dir, &file_name(tr), text.as_bytes())?;
        cells.push((tr, outcomes));
    }
    Ok(cells)
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> crate::Result<()> {
    let p = dir.join(name);
    vfaug_protocol::episodes::write_atomic(&p, bytes)
        .with_context(|| format!("writing the trace {}", p.display()))?;
    Ok(())
}
