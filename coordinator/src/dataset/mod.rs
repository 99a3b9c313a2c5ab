//! Layer 2: the dataset on disk: the MCAP writer and reader, its schemas and CDR encoding, its
//! Foxglove scene messages, the LeRobot and zarr exports, `inspect` and Fig. 1.

pub mod cdr;
pub mod export;
pub mod figure;
pub mod foxglove;
pub mod inspect;
pub mod mcap;
pub mod reader;
pub mod schema;
pub mod stream;
pub mod writer;
