//! `vfaug export`: a dataset as LeRobot v3.0, Diffusion Policy's zarr replay buffer or robomimic's HDF5
//! file.

use crate::Context;
use crate::dataset::export::{Format, OutDir, is_hdf5_name, lerobot, robomimic, zarr};
use crate::dataset::stream::DatasetStream;
use std::path::Path;

/// Options of `vfaug export`.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// The dataset (MCAP from generate/augment).
    pub dataset: std::path::PathBuf,
    /// Output format.
    pub format: crate::dataset::export::Format,
    /// Output directory (for robomimic also a file ending in `.hdf5`/`.h5`), written under a
    /// temporary name and renamed when complete.
    pub out: std::path::PathBuf,
    /// Replace the output directory if it exists.
    pub force: bool,
    /// No progress bar.
    pub quiet: bool,
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportSummary {
    /// Episodes.
    pub episodes: usize,
    /// Frames.
    pub frames: usize,
    /// Files written.
    pub files: usize,
    /// Bytes written.
    pub bytes: u64,
}

fn dir_size(p: &Path) -> crate::Result<(usize, u64)> {
    let mut files = 0;
    let mut bytes = 0;
    for e in std::fs::read_dir(p).with_context(|| format!("listing {}", p.display()))? {
        let e = e?;
        let m = e.metadata()?;
        if m.is_dir() {
            let (f, b) = dir_size(&e.path())?;
            files += f;
            bytes += b;
        } else {
            files += 1;
            bytes += m.len();
        }
    }
    Ok((files, bytes))
}

/// The `vfaug export` command.
pub fn run(args: &ExportOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    let s = if args.format == Format::Robomimic && is_hdf5_name(&args.out) {
        export_file(args)?
    } else {
        let out = OutDir::create(&args.out, args.force)?;
        let ds = DatasetStream::open(&args.dataset)?.with_progress("transitions", args.quiet);
        let s = match args.format {
            Format::Robomimic => robomimic::write(&ds, &out.file(robomimic::FILE_NAME)?)?,
            Format::Zarr => zarr::write(&ds, &out)?,
            Format::Lerobot => lerobot::write(&ds, &out)?,
        };
        let (episodes, frames) = (s.episodes, s.transitions as usize);
        let (files, bytes) = dir_size(out.path())?;
        out.finish()?;
        ExportSummary {
            episodes,
            frames,
            files,
            bytes,
        }
    };
    let fmt = args.format.name();
    rep.line(format!(
        "export {fmt}: {} episodes, {} frames -> {} ({} files, {} bytes)",
        s.episodes,
        s.frames,
        args.out.display(),
        s.files,
        s.bytes
    ));
    rep.json(&serde_json::json!({
        "format": fmt,
        "dataset": args.dataset.display().to_string(),
        "out": args.out.display().to_string(),
        "episodes": s.episodes,
        "frames": s.frames,
        "files": s.files,
        "bytes": s.bytes,
        // Memory of the whole export (the reader's peak), for the streaming check.
        "peak_rss_kb": crate::util::output::peak_rss_kb(),
    }));
    Ok(())
}

/// An export to one file (robomimic, `--out` ending in `.hdf5` or `.h5`): written under a
/// temporary name beside `--out`, renamed into place when complete, removed on any error.
fn export_file(args: &ExportOptions) -> crate::Result<ExportSummary> {
    crate::ensure_usage!(
        !args.out.is_dir(),
        "--out {} is a directory with an HDF5 name; name a file, or a directory without the \
         .hdf5/.h5 extension to hold {}",
        args.out.display(),
        robomimic::FILE_NAME
    );
    let out = OutDir::create_file(&args.out, args.force)?;
    let ds = DatasetStream::open(&args.dataset)?.with_progress("transitions", args.quiet);
    let w = robomimic::write(&ds, out.path())?;
    let bytes = std::fs::metadata(out.path())
        .with_context(|| format!("reading {}", out.path().display()))?
        .len();
    out.finish()?;
    Ok(ExportSummary {
        episodes: w.episodes,
        frames: w.transitions as usize,
        files: 1,
        bytes,
    })
}
