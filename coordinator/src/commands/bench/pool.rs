//! `vfaug bench pool`: the main job's transitions/s in-process against the pool with 1, 2, 4
//! workers (after the workers are up: throughput, not start-up), beside the machine's own
//! ceiling (`n` in-process jobs at once, and `n` threads of a loop that touches only
//! registers), the hypervisor's share of each side's CPU time, the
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
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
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

/// The median over repeats of `a[i] / b[i]`: two sides compared run by run, within a repeat,
/// where the machine's drift is smaller than between repeats.
fn paired_median(a: &[f64], b: &[f64]) -> f64 {
    let ratios: Vec<f64> = a.iter().zip(b).map(|(x, y)| x / y).collect();
    crate::util::stats::median(&ratios)
}

/// One pool side's measurements, a value a repeat.
#[derive(Default)]
struct PoolSide {
    rates: Vec<f64>,
    ratios: Vec<f64>,
    /// The share of the active workers' time in the jobs without a shard.
    idle: Vec<f64>,
    /// The share of the wall time between the jobs (the coordinator alone, e.g. between the
    /// demonstration and the rollout phase).
    between: Vec<f64>,
    /// What the hypervisor kept of the CPU time the run asked for (`util::cpu`): on a VM it
    /// moves from run to run, and with it the ratios.
    steal: Vec<f64>,
    /// The coordinator's CPU time a transition, all its threads.
    coord_us: Vec<f64>,
    /// Of it, its loop's thread (it merges the results and encodes the messages) and its
    /// dataset writer's thread (compression, checksums, the file): the parts that do not grow
    /// with the workers (camera images render on as many threads as there are workers). The
    /// busier of the two bounds the workers one coordinator can feed.
    loop_us: Vec<f64>,
    writer_us: Vec<f64>,
    /// The workers' CPU time a transition, all of them: beside the in-process job's, what
    /// moving the simulation into processes of their own costs or saves.
    worker_us: Vec<f64>,
}

/// The `vfaug bench pool` command.
pub fn run(
    args: &BenchPoolOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let mut cfg = args.run.cfg.clone();
    cfg.dataset.demos = args.demos;
    cfg.dataset.rollouts = args.rollouts;
    cfg.validate()?;
    crate::ensure!(
        args.repeats > 0 && !args.workers.is_empty(),
        "nothing to measure"
    );
    // The pool sides: (workers, every one taking shards). A count above the cores is measured
    // as the pool runs it (one worker a core takes shards, the rest stand by) and with
    // `--oversubscribe`, all of them time-sharing the cores.
    let cores = crate::util::cpu::cores();
    let sides: Vec<(usize, bool)> = args
        .workers
        .iter()
        .flat_map(|&w| std::iter::once((w, false)).chain((w > cores).then_some((w, true))))
        .collect();
    // The parallel ceiling for every worker count above one.
    let multi: Vec<usize> = args.workers.iter().copied().filter(|&w| w > 1).collect();
    let pb = progress::bar(
        args.repeats as u64 * (2 + (sides.len() + multi.len()) as u64),
        "runs",
        args.run.quiet,
    );
    let mut in_proc = Vec::new();
    let mut pools: Vec<PoolSide> = sides.iter().map(|_| PoolSide::default()).collect();
    let mut ceilings: Vec<Vec<f64>> = vec![Vec::new(); multi.len()];
    let mut ceiling_ratios: Vec<Vec<f64>> = vec![Vec::new(); multi.len()];
    let mut in_steal = Vec::new();
    let mut ceiling_steal: Vec<Vec<f64>> = vec![Vec::new(); multi.len()];
    let mut spins: Vec<Vec<f64>> = vec![Vec::new(); multi.len()];
    // The in-process job's CPU time a transition: all of the work.
    let mut in_us = Vec::new();
    for rep_i in 0..args.repeats as usize {
        // The in-process rate before and after the pool runs: this machine's speed drifts by a
        // third over minutes, and a ratio against one side of the drift is off by that much.
        let before = timed_main_job(&cfg, &mut crate::exec::InProcess::default(), 0)?;
        pb.inc(1);
        // The pool sides in turn, each repeat starting one further along: within a repeat the
        // drift favours one end, and the order must not decide pool(4) against pool(2).
        let mut rates = vec![(f64::NAN, f64::NAN); sides.len()];
        for j in 0..sides.len() {
            let k = (rep_i + j) % sides.len();
            let (side, (w, all)) = (&mut pools[k], sides[k]);
            let mut opts = crate::exec::pool::PoolOptions::new(w);
            if all {
                opts.oversubscribe();
            }
            let mut p = crate::exec::pool::Pool::start(&cfg, opts)?;
            // Throughput, not start-up: `start` returns with the first worker ready, and a run
            // of a few seconds lost up to a fifth of pool(2) to the second one coming up.
            p.wait_all_ready()?;
            let w0 = p.workers_cpu_seconds();
            let run = timed_main_job(&cfg, &mut p, 0)?;
            let w1 = p.workers_cpu_seconds();
            side.worker_us.push(match (w0, w1) {
                (Some(a), Some(b)) => 1e6 * (b - a) / run.transitions.max(1) as f64,
                _ => f64::NAN,
            });
            let (e, w_us) = (run.exec, 1e6 * run.secs * p.active() as f64);
            side.idle.push(e.worker_idle_us as f64 / w_us);
            side.between.push(1.0 - e.run_us as f64 / (1e6 * run.secs));
            rates[k] = (run.rate(), run.steal);
            side.coord_us.push(run.own_cpu_us_per_transition());
            side.loop_us.push(run.main_cpu_us_per_transition());
            side.writer_us.push(run.writer_cpu_us_per_transition());
            drop(p);
            pb.inc(1);
        }
        let mut par = Vec::new();
        for (k, &w) in multi.iter().enumerate() {
            par.push(parallel_in_process(&cfg, w)?);
            spins[k].push(crate::util::cpu::spin_ratio(
                w,
                crate::util::cpu::SPIN_SECONDS,
            ));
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
        for (side, (r, st)) in pools.iter_mut().zip(rates) {
            side.rates.push(r);
            side.ratios.push(r / base);
            side.steal.push(st);
        }
        for (k, (r, st)) in par.into_iter().enumerate() {
            ceilings[k].push(r);
            ceiling_ratios[k].push(r / base);
            ceiling_steal[k].push(st);
        }
    }
    pb.finish_and_clear();
    let median = crate::util::stats::median;
    let base = median(&in_proc);
    let in_st = median(&in_steal);
    rep.line(format!(
        "bench pool: {} demos + {} rollouts a run, {} repeats, {cores} cores; in-process {base:.0} \
         transitions/s (the hypervisor kept {} of the CPU time it asked for)",
        args.demos,
        args.rollouts,
        args.repeats,
        percent(in_st)
    ));
    let mut report = serde_json::Map::new();
    report.insert("cores".into(), json!(cores));
    report.insert("in_process_transitions_per_s".into(), json!(base));
    report.insert("in_process_steal_share".into(), finite(in_st));
    let in_cpu = median(&in_us);
    report.insert("in_process_cpu_us_per_transition".into(), finite(in_cpu));
    // Against the pool at one worker a core, run by run (the drift between runs of a repeat
    // is smaller than between repeats): what more workers than cores buy, or cost.
    let at_cores = sides.iter().position(|&s| s == (cores, false));
    for (side, &(w, all)) in pools.iter().zip(&sides) {
        let mut vs = String::new();
        if let Some(c) = at_cores.filter(|_| w > cores) {
            let p = paired_median(&side.rates, &pools[c].rates);
            let key = if all { "oversubscribed_" } else { "" };
            report.insert(format!("pool_{w}_{key}vs_pool_{cores}"), finite(p));
            vs = format!(", {p:.3} of pool({cores}) run by run");
        }
        let (r, q) = (median(&side.rates), median(&side.ratios));
        let (i, b) = (median(&side.idle), median(&side.between));
        let st = median(&side.steal);
        let (cu, lu) = (median(&side.coord_us), median(&side.loop_us));
        let wu = median(&side.writer_us);
        let ku = median(&side.worker_us);
        // `max` passes over a NaN: without a writer thread the loop's is the bound.
        let feeds = in_cpu / lu.max(wu);
        let (name, key) = match (all, w > cores) {
            (true, _) => (
                format!("pool({w}), all taking shards"),
                format!("pool_{w}_oversubscribed"),
            ),
            (false, true) => (format!("pool({w}), {cores} at once"), format!("pool_{w}")),
            (false, false) => (format!("pool({w})"), format!("pool_{w}")),
        };
        rep.line(format!(
            "  {name}: {r:.0} transitions/s, {q:.3} of in-process(1) (median){vs}; active workers \
             without a shard {:.1} % of their time, {:.1} % of the wall time between the phases; \
             the hypervisor kept {} of the CPU time asked for; the workers {ku:.1} µs of CPU a \
             transition and the coordinator {cu:.1}, {lu:.1} of it on its loop's thread and \
             {wu:.1} on its writer's, against the in-process job's {in_cpu:.1} (one coordinator \
             keeps up with about {feeds:.0} workers, given cores for them, its two threads and \
             any render threads)",
            100.0 * i,
            100.0 * b,
            percent(st),
        ));
        report.insert(format!("{key}_transitions_per_s"), json!(r));
        report.insert(format!("{key}_ratio"), json!(q));
        report.insert(format!("{key}_steal_share"), finite(st));
        report.insert(
            format!("{key}_coordinator_cpu_us_per_transition"),
            finite(cu),
        );
        report.insert(
            format!("{key}_coordinator_loop_cpu_us_per_transition"),
            finite(lu),
        );
        report.insert(
            format!("{key}_coordinator_writer_cpu_us_per_transition"),
            finite(wu),
        );
        report.insert(format!("{key}_worker_cpu_us_per_transition"), finite(ku));
        report.insert(
            format!("{key}_workers_one_coordinator_feeds"),
            finite(feeds),
        );
        report.insert(format!("{key}_worker_idle_share"), json!(i));
        report.insert(format!("{key}_between_phases_share"), json!(b));
    }
    for (k, &w) in multi.iter().enumerate() {
        let (r, q) = (median(&ceilings[k]), median(&ceiling_ratios[k]));
        let st = median(&ceiling_steal[k]);
        // The pool (as it runs by default) against the ceiling, run by run: how much of what
        // this machine gave n jobs at that moment the pool got.
        let of_ceiling = sides
            .iter()
            .position(|&s| s == (w, false))
            .map(|i| paired_median(&pools[i].rates, &ceilings[k]));
        let vs = of_ceiling.map_or(String::new(), |p| {
            format!("; pool({w}) got {p:.3} of it run by run")
        });
        let spin = median(&spins[k]);
        let (lo, hi) = spins[k]
            .iter()
            .fold((f64::INFINITY, 0.0_f64), |(a, b), &x| (a.min(x), b.max(x)));
        rep.line(format!(
            "  {w} in-process jobs at once (the machine's ceiling for pool({w})): {r:.0} \
             transitions/s = {q:.3} of one (median){vs}; the hypervisor kept {}; {w} threads \
             of a register-only loop got {spin:.3} of one (median, {lo:.3}–{hi:.3})",
            percent(st)
        ));
        report.insert(format!("spin_{w}_ratio"), finite(spin));
        if let Some(p) = of_ceiling {
            report.insert(format!("pool_{w}_of_ceiling"), finite(p));
        }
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
