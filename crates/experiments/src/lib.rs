//! The experiments on top of the pipeline, each a command of `espelho` with its
//! own arguments: `compare` (error against run time for every method), the
//! `mirrors-study`, `bench` (ray rates against the bare traversal), `metrics` and
//! the `stability` battery, with their one plotting module ([`plot`]).

pub mod bench;
pub mod compare;
pub mod metrics;
pub mod mirrors_study;
pub mod plot;
pub mod stability;
