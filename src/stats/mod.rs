//! Statistics over seeds: percentiles and the per-method aggregation of run folders.

pub mod aggregate;
pub mod discover;
pub mod markdown;
pub mod percentile;

pub use percentile::{Distribution, percentile};
