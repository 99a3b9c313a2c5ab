//! Layer 2: the dataset on disk: the MCAP writer and reader, its schemas and CDR encoding, its
//! Foxglove scene messages and camera images, and the exports.

pub(crate) mod cameras;
pub mod cdr;
mod chunks;
pub mod export;
pub mod foxglove;
mod latched;
pub mod mcap;
mod pipe;
pub mod reader;
pub mod schema;
pub mod stream;
pub mod writer;
