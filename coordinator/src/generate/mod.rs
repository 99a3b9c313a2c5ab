//! Layer 4: generating a dataset: the plan of a run, scripted episodes, demonstrations,
//! velocity-field and on-policy recoveries, the parts and walks that shards and the service
//! share, and the summary every path writes.

pub mod demos;
pub mod part;
pub mod plan;
pub mod rollouts;
pub mod sampling;
pub mod sim;
pub mod summary;
pub mod variant;
pub mod walk;
