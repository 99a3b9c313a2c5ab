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

/// Whether `--out` names the robomimic file itself (`.hdf5`, `.h5`) rather than a directory
/// to hold it.
pub fn is_hdf5_name(out: &Path) -> bool {
    out.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("hdf5") || e.eq_ignore_ascii_case("h5"))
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
