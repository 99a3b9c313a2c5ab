//! `vfaug export`: a vfaug MCAP dataset as the training stacks' own formats.
//!
//! * [`zarr`]: Diffusion Policy's replay buffer (zarr v2: `data/<key>` concatenated over time,
//!   `meta/episode_ends`), written directly — the format is a few JSON files and raw chunks.
//! * [`lerobot`]: a LeRobot v3.0 dataset (parquet through the `parquet`/`arrow` crates, JSON
//!   metadata).
//!
//! * [`robomimic`]: robomimic's (and MimicGen's) HDF5 file, written episode by episode while the
//!   MCAP file is streamed.
//!
//! Every format streams the dataset ([`DatasetStream`]: an episode at a time, with its camera
//! images), so memory is flat in the dataset's size, and writes into a hidden temporary
//! directory (or file) beside `--out` that is renamed into place when complete, so a failed
//! export leaves nothing behind. The same dataset gives the same bytes.

pub mod hdf5;
pub mod lerobot;
pub mod robomimic;
pub mod table;
pub mod zarr;

pub use table::{OutDir, action_names, element_names, observation_names};

use crate::dataset::stream::DatasetStream;

use crate::Context;
use std::path::Path;

/// Formats of `vfaug export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// LeRobot v3.0: meta/*.json, meta/*.parquet, data/chunk-XXX/file-XXX.parquet.
    Lerobot,
    /// Diffusion Policy's zarr v2 replay buffer: data/<key>, meta/episode_ends.
    Zarr,
    /// robomimic's HDF5 file: data/demo_<i>/{obs,next_obs,actions,rewards,dones}, mask/*.
    Robomimic,
}

impl Format {
    /// The format's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Format::Lerobot => "lerobot",
            Format::Zarr => "zarr",
            Format::Robomimic => "robomimic",
        }
    }
}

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

/// Whether `--out` names the robomimic file itself (`.hdf5`, `.h5`) rather than a directory
/// to hold it.
pub fn is_hdf5_name(out: &Path) -> bool {
    out.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("hdf5") || e.eq_ignore_ascii_case("h5"))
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
pub fn export_cmd(
    args: &ExportOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use vfaug_protocol::layout::{ACTION_DIM, OBS_DIM};

    #[test]
    fn element_names_cover_the_flat_vectors() {
        let o = observation_names();
        assert_eq!(o.len(), OBS_DIM);
        assert_eq!(o[0], "ee_pos.x");
        assert_eq!(o[5], "gripper_opening");
        assert_eq!(o[12], "cube_quat.w");
        assert_eq!(action_names().len(), ACTION_DIM);
    }
}
