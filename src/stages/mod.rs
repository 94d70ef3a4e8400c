//! The stages the root package provides: the exploration phases of MC-PILCO and of
//! the paper's GP-iLQR.

mod ilqr_exploration;
mod random;

pub use ilqr_exploration::IlqrExploration;
pub use random::RandomExploration;
