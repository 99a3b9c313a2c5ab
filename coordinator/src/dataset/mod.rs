//! Layer 2: the dataset on disk: the MCAP writer and reader, its Foxglove scene messages, the
//! LeRobot and zarr exports and `inspect`.

pub mod export;
pub mod foxglove;
pub mod mcap;
