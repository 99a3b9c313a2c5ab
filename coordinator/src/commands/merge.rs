//! `vfaug merge`: shard directories merged into the dataset an unsharded `generate` writes.

use crate::generate::summary::RunFacts;
use crate::shard::manifest::{ShardDir, check_set};
use crate::shard::merge::merge_into;

/// Options of `vfaug merge`.
#[derive(Debug, Clone)]
pub struct MergeOptions {
    /// Shard directories (from `vfaug generate --shard-index I --shard-count N`), any order.
    pub shards: Vec<std::path::PathBuf>,
    /// Output directory (dataset.mcap and summary.json, as `vfaug generate` writes them).
    pub out: std::path::PathBuf,
    /// Replace an existing dataset in the output directory.
    pub force: bool,
    /// Where items run should the shards hold too few successes (rarely needed).
    pub pool: crate::exec::Placement,
    /// No progress bar.
    pub quiet: bool,
}

/// The `vfaug merge` command.
pub fn run(args: &MergeOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    // As `generate`: a signal aborts up to the dataset's rename and is ignored after it.
    let _signals = crate::util::signal::Region::enter();
    let t0 = std::time::Instant::now();
    let data_path = args.out.join("dataset.mcap");
    crate::util::output::check_writable(&data_path, args.force)?;
    let shards = args
        .shards
        .iter()
        .map(|d| ShardDir::open(d))
        .collect::<crate::Result<Vec<_>>>()?;
    let shards = check_set(shards)?;
    let pool = args.pool;
    let render = pool.render_threads;
    // A pool only for a shortfall, checked then against the shards' configuration (the one
    // check of `--workers` on this path: the resolve step has no configuration to check it by).
    let (g, computed) = merge_into(&shards, &data_path, render, &mut |cfg| {
        pool.check(cfg)?;
        pool.executor(cfg)
    })?;
    let secs = t0.elapsed().as_secs_f64();
    let s = g.built.summary(
        &data_path,
        RunFacts {
            seconds: Some(secs),
            shards: Some(shards.len()),
            items_computed_by_merge: Some(computed),
            ..RunFacts::default()
        },
    );
    s.write(&args.out.join("summary.json"))?;
    rep.line(format!(
        "merge: {} shards -> {} ({} trajectories: {} demo, {} field, {} rnd; {} transitions; \
         sha256 {}) in {secs:.1} s{}",
        shards.len(),
        data_path.display(),
        s.trajectories,
        s.by_source.demo,
        s.by_source.field,
        s.by_source.rnd,
        s.transitions,
        &s.sha256[..12],
        if computed > 0 {
            format!(", {computed} items computed here")
        } else {
            String::new()
        }
    ));
    rep.json(&s.json());
    Ok(())
}
