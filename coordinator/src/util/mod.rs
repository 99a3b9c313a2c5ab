//! Layer 0: helpers every other layer uses and that know nothing of vfaug's pipeline: atomic
//! output, hashing, statistics, progress bars and plot fonts.

pub mod output;
pub mod plot;
pub mod progress;
