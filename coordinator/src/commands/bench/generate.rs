//! `vfaug bench generate`: the main job (`vfaug generate`'s "w/ aug" dataset of the
//! configuration), in-process and on the pool, against the environment's control-step rate at
//! the same physics settings — and against the same job replaying every rollout start (how it
//! ran before rollouts restored the demonstrations' saved states; `--reference-config` gives
//! the reference another configuration, such as the previous physics), all in one run.
//!
//! Each repeat runs every side once, in turn, so a slow spell of the shared machine hits all of
//! them; ratios are taken within a repeat and the medians reported. The pool sides include the
//! pool's start-up (the main job as a user runs it).

use super::{episode_inits, run_env};
use super::{finite, percent};
use crate::exec::pool::{Pool, PoolOptions};
use crate::exec::{Executor, InProcess};
use crate::util::cpu::steal_during;
use crate::util::progress;
use crate::util::stats::median;
use serde_json::json;
use std::time::Instant;
use vfaug_worker::CubeLiftEnv;

/// Options of `vfaug bench generate`.
#[derive(Debug, Clone)]
pub struct BenchGenerateOptions {
    /// Worker counts measured (each against the in-process run).
    pub workers: Vec<usize>,
    /// Measurements of each side (the median is reported).
    pub repeats: u32,
    /// Also measure the replaying reference (in-process and on the first worker count).
    pub reference: bool,
    /// The reference's configuration file and its configuration (`--reference-config`, loaded
    /// by the resolve step; default: the measured one), e.g. the previous physics.
    pub reference_config: Option<(std::path::PathBuf, vfaug_protocol::Config)>,
    /// Scripted episodes of each environment-rate measurement.
    pub sim_episodes: u64,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// One run of the main job on `exec`: (seconds, transitions, steal share).
fn main_job(
    cfg: &vfaug_protocol::Config,
    exec: &mut dyn Executor,
) -> crate::Result<(f64, u64, f64)> {
    let r = super::timed_main_job(cfg, exec, cfg.run.seed)?;
    Ok((r.secs, r.transitions, r.steal))
}

/// The main job on a pool started for it, start-up included: (seconds, transitions, steal share).
fn on_pool(
    cfg: &vfaug_protocol::Config,
    workers: usize,
    replay: bool,
) -> crate::Result<(f64, u64, f64)> {
    let t = Instant::now();
    let (n, steal) = steal_during(|| -> crate::Result<u64> {
        let mut opts = PoolOptions::new(workers);
        opts.replay_starts = replay;
        let mut pool = Pool::start(cfg, opts)?;
        let (_, n, _) = main_job(cfg, &mut pool)?;
        drop(pool);
        Ok(n)
    });
    Ok((t.elapsed().as_secs_f64(), n?, steal))
}

/// The `vfaug bench generate` command.
pub fn run(
    args: &BenchGenerateOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let cfg = &args.run.cfg;
    let ref_cfg = args.reference_config.as_ref().map_or(cfg, |(_, c)| c);
    crate::ensure!(
        args.repeats > 0 && args.sim_episodes > 0 && !args.workers.is_empty(),
        "--repeats, --sim-episodes and --workers must be ≥ 1"
    );
    let inits = episode_inits(&cfg.task, args.sim_episodes);
    let mut env = CubeLiftEnv::new(&cfg.task);
    let sides = 2 + args.workers.len() as u64 + 2 * args.reference as u64;
    let pb = progress::bar(args.repeats as u64 * sides, "runs", args.run.quiet);
    let mut env_rate = Vec::new();
    let (mut inproc, mut inproc_s, mut eff) = (Vec::new(), Vec::new(), Vec::new());
    let (mut replay, mut replay_s, mut speedup) = (Vec::new(), Vec::new(), Vec::new());
    let (mut pool_replay_s, mut pool_speedup) = (Vec::new(), Vec::new());
    let n_w = args.workers.len();
    let (mut pool_rate, mut pool_s, mut pool_ratio) = (
        vec![Vec::new(); n_w],
        vec![Vec::new(); n_w],
        vec![Vec::new(); n_w],
    );
    // The hypervisor's share of the CPU time each side asked for (`util::cpu`): on a VM it
    // moves between the sides of one repeat.
    let (mut env_steal, mut in_steal) = (Vec::new(), Vec::new());
    let mut pool_steal = vec![Vec::new(); n_w];
    let mut transitions = 0;
    for rep_i in 0..args.repeats as usize {
        let t = Instant::now();
        let ((steps, _), st_env) = steal_during(|| run_env(&mut env, &inits, false));
        let e = steps as f64 / t.elapsed().as_secs_f64();
        env_rate.push(e);
        env_steal.push(st_env);
        pb.inc(1);
        let (s, n, st_in) = main_job(cfg, &mut InProcess::default())?;
        transitions = n;
        let r = n as f64 / s;
        inproc.push(r);
        inproc_s.push(s);
        eff.push(r / e);
        in_steal.push(st_in);
        pb.inc(1);
        // The pool sides in turn, each repeat starting one further along, so the drift within
        // a repeat does not favour the first.
        for j in 0..n_w {
            let k = (rep_i + j) % n_w;
            let (s, n, st) = on_pool(cfg, args.workers[k], false)?;
            pool_rate[k].push(n as f64 / s);
            pool_s[k].push(s);
            pool_ratio[k].push(n as f64 / s / r);
            pool_steal[k].push(st);
            pb.inc(1);
        }
        if args.reference {
            let (s, n, _) = main_job(ref_cfg, &mut InProcess::replaying())?;
            replay.push(n as f64 / s);
            replay_s.push(s);
            speedup.push(s / inproc_s[inproc_s.len() - 1]);
            pb.inc(1);
            let (s, _, _) = on_pool(ref_cfg, args.workers[0], true)?;
            pool_replay_s.push(s);
            pool_speedup.push(s / pool_s[0][pool_s[0].len() - 1]);
            pb.inc(1);
        }
    }
    pb.finish_and_clear();
    let (env_m, in_m, eff_m) = (median(&env_rate), median(&inproc), median(&eff));
    rep.line(format!(
        "bench generate: the main job ({transitions} transitions), {} repeats, medians",
        args.repeats
    ));
    let (env_st, in_st) = (median(&env_steal), median(&in_steal));
    rep.line(format!(
        "  environment {env_m:.0} control steps/s; in-process {in_m:.0} transitions/s in {:.1} s \
         = {eff_m:.3} of the environment",
        median(&inproc_s)
    ));
    rep.line(format!(
        "  the hypervisor kept {} of the CPU time asked for while the environment ran, {} \
         while the in-process job ran",
        percent(env_st),
        percent(in_st)
    ));
    let mut out = serde_json::Map::new();
    out.insert("bench".into(), json!("generate"));
    out.insert("transitions".into(), json!(transitions));
    out.insert("repeats".into(), json!(args.repeats));
    out.insert("env_control_steps_per_s".into(), json!(env_m));
    out.insert("in_process_transitions_per_s".into(), json!(in_m));
    out.insert("in_process_seconds".into(), json!(median(&inproc_s)));
    out.insert("in_process_of_env".into(), json!(eff_m));
    out.insert("env_steal_share".into(), finite(env_st));
    out.insert("in_process_steal_share".into(), finite(in_st));
    for (k, &w) in args.workers.iter().enumerate() {
        let (r, s, q) = (
            median(&pool_rate[k]),
            median(&pool_s[k]),
            median(&pool_ratio[k]),
        );
        let st = median(&pool_steal[k]);
        rep.line(format!(
            "  pool({w}): {r:.0} transitions/s in {s:.1} s (start-up included); pool({w}) / \
             in-process = {q:.3}; the hypervisor kept {}",
            percent(st)
        ));
        out.insert(format!("pool_{w}_transitions_per_s"), json!(r));
        out.insert(format!("pool_{w}_seconds"), json!(s));
        out.insert(format!("pool_{w}_ratio"), json!(q));
        out.insert(format!("pool_{w}_steal_share"), finite(st));
    }
    if args.reference {
        let w = args.workers[0];
        rep.line(format!(
            "  reference ({}, replaying every start): in-process {:.1} s ({:.0} transitions/s), \
             pool({w}) {:.1} s; the main job is {:.2}× faster in-process, {:.2}× on pool({w})",
            args.reference_config
                .as_ref()
                .map_or("the same configuration".into(), |(p, _)| p
                    .display()
                    .to_string()),
            median(&replay_s),
            median(&replay),
            median(&pool_replay_s),
            median(&speedup),
            median(&pool_speedup)
        ));
        out.insert(
            "reference_config".into(),
            json!(
                args.reference_config
                    .as_ref()
                    .map(|(p, _)| p.display().to_string())
            ),
        );
        out.insert("replay_in_process_seconds".into(), json!(median(&replay_s)));
        out.insert(
            "replay_in_process_transitions_per_s".into(),
            json!(median(&replay)),
        );
        out.insert(
            format!("replay_pool_{w}_seconds"),
            json!(median(&pool_replay_s)),
        );
        out.insert("speedup_in_process".into(), json!(median(&speedup)));
        out.insert(format!("speedup_pool_{w}"), json!(median(&pool_speedup)));
    }
    rep.json(&serde_json::Value::Object(out));
    Ok(())
}
