//! `vfaug clean`: removes what runs that were killed (SIGKILL, OOM, a lost node) left behind.
//!
//! A run cleans up after itself on every exit it sees, and the next pool removes the leftovers
//! of dead runs before it starts; this command does the same on demand, for operators who want
//! a node clean without starting a run, and also sweeps output folders for the temporaries of
//! dead writers. Only what belongs to a process that is no longer running is touched.

use std::path::PathBuf;

/// Options of `vfaug clean`.
#[derive(Debug, Clone, Default)]
pub struct CleanOptions {
    /// Output folders to sweep (recursively) for `.<name>.<pid>.tmp` of dead processes.
    pub dirs: Vec<PathBuf>,
    /// List, remove nothing.
    pub dry_run: bool,
}

/// The `vfaug clean` command.
pub fn run(args: &CleanOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    for d in &args.dirs {
        crate::ensure_usage!(d.is_dir(), "{} is not a directory", d.display());
    }
    let stale = if args.dry_run {
        crate::exec::pool::stale_runs()
    } else {
        crate::exec::pool::clean_stale_runs()
    };
    let mut temps = Vec::new();
    for d in &args.dirs {
        temps.extend(if args.dry_run {
            vfaug_protocol::episodes::dead_temps_in(d)
        } else {
            vfaug_protocol::episodes::remove_dead_temps_in(d)
        });
    }
    let verb = if args.dry_run {
        "would remove"
    } else {
        "removed"
    };
    let all = [&stale.files, &stale.empty_node_dirs, &stale.configs, &temps];
    for p in all.into_iter().flatten() {
        rep.line(format!("{verb} {}", p.display()));
    }
    rep.line(format!(
        "clean: {verb} {} shared-memory and iceoryx2 files of {} dead runs, {} empty iceoryx2 \
         node folders, {} configuration copies, {} temporaries",
        stale.files.len(),
        stale.prefixes.len(),
        stale.empty_node_dirs.len(),
        stale.configs.len(),
        temps.len()
    ));
    let paths = |v: &[PathBuf]| {
        v.iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
    };
    rep.json(&serde_json::json!({
        "dry_run": args.dry_run,
        "dead_runs": stale.prefixes,
        "run_files": paths(&stale.files),
        "empty_node_dirs": paths(&stale.empty_node_dirs),
        "config_copies": paths(&stale.configs),
        "temporaries": paths(&temps),
    }));
    Ok(())
}
