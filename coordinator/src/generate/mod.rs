//! Layer 4: generating a dataset: scripted episodes, demonstrations, velocity-field and
//! on-policy recoveries, and the paper's three variants.

pub mod demos;
pub mod sampling;
pub mod sim;
pub mod variant;
