//! The stages the root package provides: the exploration phases of MC-PILCO and of
//! the paper's GP-iLQR, and EB-MC-PILCO's policy pretraining.

mod ilqr_exploration;
mod pretrain;
mod random;

pub use ilqr_exploration::{ExplorationState, IlqrExploration, IlqrTrialMetrics};
pub use pretrain::{PretrainChoice, PretrainMetrics, PretrainPolicy, Relabel, simulate_on_model};
pub use random::RandomExploration;
