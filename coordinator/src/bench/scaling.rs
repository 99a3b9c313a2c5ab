//! `vfaug bench pool`: the main job's transitions/s in-process against the pool with 1, 2, 4
//! workers (after the workers are up: throughput, not start-up), beside the machine's own
//! ceiling (`n` in-process jobs at once), the hypervisor's share of each side's CPU time, the
//! coordinator's CPU time a transition, and optionally the coordinator's peak memory.

use super::{TimedRun, finite, percent, timed_main_job};
use crate::util::progress;
use serde_json::json;
use std::time::Instant;

/// Options of `vfaug bench pool`.
#[derive(Debug, Clone)]
pub struct BenchPoolOptions {
    /// Demonstrations per measured run.
    pub demos: u64,
    /// Rollouts per measured run.
    pub rollouts: u64,
    /// Worker counts measured.
    pub workers: Vec<usize>,
    /// Measurements of each (the median is reported).
    pub repeats: u32,
    /// Also measure the coordinator's peak RSS generating 700 and 7,000 trajectories.
    pub rss: bool,
    /// Shared options.
    pub common: crate::util::Common,
}

/// Peak RSS of a `vfaug generate` subprocess producing `demos` + `rollouts` trajectories.
fn generate_rss(demos: u64, rollouts: u64) -> crate::Result<(u64, f64)> {
    let dir =
        std::env::temp_dir().join(format!("vfaug-bench-rss-{}-{rollouts}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let cfg = dir.join("cfg.toml");
    std::fs::write(
        &cfg,
        format!("[dataset]\ndemos = {demos}\nrollouts = {rollouts}\n"),
    )?;
    let out = std::process::Command::new(std::env::current_exe()?)
        .args(["generate", "--quiet", "--json", "--force", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&dir)
        .output()?;
    let _ = std::fs::remove_dir_all(&dir);
    crate::ensure!(
        out.status.success(),
        "generate failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let j: serde_json::Value = text
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .ok_or_else(|| crate::err!("generate printed no JSON"))?;
    let kb = j["coordinator_peak_rss_kb"].as_u64().unwrap_or(0);
    Ok((kb, j["seconds"].as_f64().unwrap_or(0.0)))
}

/// `n` in-process main jobs at once on `n` threads, as transitions/s in all: what this machine's
/// cores give to `n` independent copies of the job, with no coordinator, messaging or shared
/// output — the ceiling a pool of `n` can reach here. (On a VM whose cores share a physical core
/// or its memory bandwidth this is below `n` × one job, and no pool can do better.) Returns
/// the rate and the steal share of its interval.
fn parallel_in_process(cfg: &vfaug_protocol::Config, n: usize) -> crate::Result<(f64, f64)> {
    let t = Instant::now();
    let (runs, steal): (Vec<crate::Result<TimedRun>>, f64) = crate::util::cpu::steal_during(|| {
        std::thread::scope(|s| {
            let hs: Vec<_> = (0..n)
                .map(|_| s.spawn(|| timed_main_job(cfg, &mut crate::exec::InProcess::default(), 0)))
                .collect();
            hs.into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err(crate::err!("a parallel job panicked")))
                })
                .collect()
        })
    });
    let wall = t.elapsed().as_secs_f64();
    let mut total = 0;
    for r in runs {
        total += r?.transitions;
    }
    Ok((total as f64 / wall, steal))
}

/// The `vfaug bench pool` command.
pub fn pool(
    args: &BenchPoolOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let mut cfg = crate::util::load_config(args.common.config.as_deref())?;
    cfg.dataset.demos = args.demos;
    cfg.dataset.rollouts = args.rollouts;
    cfg.validate()?;
    crate::ensure!(
        args.repeats > 0 && !args.workers.is_empty(),
        "nothing to measure"
    );
    // The parallel ceiling for every worker count above one.
    let multi: Vec<usize> = args.workers.iter().copied().filter(|&w| w > 1).collect();
    let pb = progress::bar(
        args.repeats as u64 * (2 + (args.workers.len() + multi.len()) as u64),
        "runs",
        args.common.quiet,
    );
    let mut in_proc = Vec::new();
    let mut pool_rates: Vec<Vec<f64>> = vec![Vec::new(); args.workers.len()];
    let mut ratios: Vec<Vec<f64>> = vec![Vec::new(); args.workers.len()];
    // Where a pool's run loses against n busy workers: the share of the workers' time in the
    // jobs without a shard, and the share of the wall time between the jobs (the coordinator
    // alone, e.g. between the demonstration and the rollout phase).
    let mut idle: Vec<Vec<f64>> = vec![Vec::new(); args.workers.len()];
    let mut between: Vec<Vec<f64>> = vec![Vec::new(); args.workers.len()];
    let mut ceilings: Vec<Vec<f64>> = vec![Vec::new(); multi.len()];
    let mut ceiling_ratios: Vec<Vec<f64>> = vec![Vec::new(); multi.len()];
    // What the hypervisor kept of the CPU time each run asked for (`util::cpu`): on a VM it
    // moves from run to run, and with it the ratios.
    let mut in_steal = Vec::new();
    let mut pool_steal: Vec<Vec<f64>> = vec![Vec::new(); args.workers.len()];
    let mut ceiling_steal: Vec<Vec<f64>> = vec![Vec::new(); multi.len()];
    // The coordinator's CPU time a transition: what bounds the workers one coordinator can feed
    // (it writes the whole file); beside it the in-process job's, all of the work.
    let mut coord_us: Vec<Vec<f64>> = vec![Vec::new(); args.workers.len()];
    // Of it, its loop's thread: the part that does not grow with the workers (camera images
    // render on as many threads as there are workers).
    let mut loop_us: Vec<Vec<f64>> = vec![Vec::new(); args.workers.len()];
    let mut in_us = Vec::new();
    for _ in 0..args.repeats {
        // The in-process rate before and after the pool runs: this machine's speed drifts by a
        // third over minutes, and a ratio against one side of the drift is off by that much.
        let before = timed_main_job(&cfg, &mut crate::exec::InProcess::default(), 0)?;
        pb.inc(1);
        let mut rates = Vec::new();
        for (k, &w) in args.workers.iter().enumerate() {
            let mut p =
                crate::exec::pool::Pool::start(&cfg, crate::exec::pool::PoolOptions::new(w))?;
            // Throughput, not start-up: `start` returns with the first worker ready, and a run
            // of a few seconds lost up to a fifth of pool(2) to the second one coming up.
            p.wait_all_ready()?;
            let run = timed_main_job(&cfg, &mut p, 0)?;
            let (e, w_us) = (run.exec, 1e6 * run.secs * w as f64);
            idle[k].push(e.worker_idle_us as f64 / w_us);
            between[k].push(1.0 - e.run_us as f64 / (1e6 * run.secs));
            rates.push((run.rate(), run.steal));
            coord_us[k].push(run.own_cpu_us_per_transition());
            loop_us[k].push(run.main_cpu_us_per_transition());
            drop(p);
            pb.inc(1);
        }
        let mut par = Vec::new();
        for &w in &multi {
            par.push(parallel_in_process(&cfg, w)?);
            pb.inc(1);
        }
        let after = timed_main_job(&cfg, &mut crate::exec::InProcess::default(), 0)?;
        pb.inc(1);
        let base = 0.5 * (before.rate() + after.rate());
        in_proc.push(base);
        in_steal.push(0.5 * (before.steal + after.steal));
        for r in [&before, &after] {
            in_us.push(r.own_cpu_us_per_transition());
        }
        for (k, (r, st)) in rates.into_iter().enumerate() {
            pool_rates[k].push(r);
            ratios[k].push(r / base);
            pool_steal[k].push(st);
        }
        for (k, (r, st)) in par.into_iter().enumerate() {
            ceilings[k].push(r);
            ceiling_ratios[k].push(r / base);
            ceiling_steal[k].push(st);
        }
    }
    pb.finish_and_clear();
    let base = crate::util::stats::median(&in_proc);
    let in_st = crate::util::stats::median(&in_steal);
    rep.line(format!(
        "bench pool: {} demos + {} rollouts a run, {} repeats; in-process {base:.0} transitions/s \
         (the hypervisor kept {} of the CPU time it asked for)",
        args.demos,
        args.rollouts,
        args.repeats,
        percent(in_st)
    ));
    let mut report = serde_json::Map::new();
    report.insert("in_process_transitions_per_s".into(), json!(base));
    report.insert("in_process_steal_share".into(), finite(in_st));
    let in_cpu = crate::util::stats::median(&in_us);
    report.insert("in_process_cpu_us_per_transition".into(), finite(in_cpu));
    for (k, &w) in args.workers.iter().enumerate() {
        let (r, q) = (
            crate::util::stats::median(&pool_rates[k]),
            crate::util::stats::median(&ratios[k]),
        );
        let (i, b) = (
            crate::util::stats::median(&idle[k]),
            crate::util::stats::median(&between[k]),
        );
        let st = crate::util::stats::median(&pool_steal[k]);
        let cu = crate::util::stats::median(&coord_us[k]);
        let lu = crate::util::stats::median(&loop_us[k]);
        rep.line(format!(
            "  pool({w}): {r:.0} transitions/s, pool({w}) / in-process(1) = {q:.3} (median); \
             workers without a shard {:.1} % of their time, {:.1} % of the wall time between \
             the phases; the hypervisor kept {} of the CPU time asked for; the coordinator \
             {cu:.1} µs of CPU a transition, {lu:.1} of it on its loop's thread, against the \
             in-process job's {in_cpu:.1} (one coordinator's loop keeps up with about {:.0} \
             workers, given cores for them and any render threads)",
            100.0 * i,
            100.0 * b,
            percent(st),
            in_cpu / lu
        ));
        report.insert(format!("pool_{w}_transitions_per_s"), json!(r));
        report.insert(format!("pool_{w}_ratio"), json!(q));
        report.insert(format!("pool_{w}_steal_share"), finite(st));
        report.insert(
            format!("pool_{w}_coordinator_cpu_us_per_transition"),
            finite(cu),
        );
        report.insert(
            format!("pool_{w}_coordinator_loop_cpu_us_per_transition"),
            finite(lu),
        );
        report.insert(
            format!("pool_{w}_workers_one_coordinator_feeds"),
            finite(in_cpu / lu),
        );
        report.insert(format!("pool_{w}_worker_idle_share"), json!(i));
        report.insert(format!("pool_{w}_between_phases_share"), json!(b));
    }
    for (k, &w) in multi.iter().enumerate() {
        let (r, q) = (
            crate::util::stats::median(&ceilings[k]),
            crate::util::stats::median(&ceiling_ratios[k]),
        );
        let st = crate::util::stats::median(&ceiling_steal[k]);
        rep.line(format!(
            "  {w} in-process jobs at once (the machine's ceiling for pool({w})): {r:.0} \
             transitions/s = {q:.3} of one (median); the hypervisor kept {}",
            percent(st)
        ));
        report.insert(format!("parallel_{w}_transitions_per_s"), json!(r));
        report.insert(format!("parallel_{w}_ratio"), json!(q));
        report.insert(format!("parallel_{w}_steal_share"), finite(st));
    }
    if args.rss {
        let (small, s_secs) = generate_rss(200, 500)?;
        let (large, l_secs) = generate_rss(200, 6800)?;
        let ratio = large as f64 / small.max(1) as f64;
        rep.line(format!(
            "  coordinator peak RSS: {small} KiB for 700 trajectories ({s_secs:.0} s), {large} KiB \
             for 7,000 ({l_secs:.0} s): ratio {ratio:.3}"
        ));
        report.insert("rss_kb_700".into(), json!(small));
        report.insert("rss_kb_7000".into(), json!(large));
        report.insert("rss_ratio".into(), json!(ratio));
    }
    rep.json(&serde_json::Value::Object(report));
    Ok(())
}
