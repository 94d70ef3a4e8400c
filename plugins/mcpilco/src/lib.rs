//! # ebpilco-mcpilco
//!
//! MC-PILCO policy search on the particle simulation of [`ebpilco_api::particles`]:
//! `M` particles through any [`ebpilco_api::DynamicsModel`] under any differentiable
//! [`ebpilco_api::Policy`], with the reparameterised next-state samples
//! `x' = mean + √var ⊙ ε`, and the exact gradient of the Monte-Carlo cost estimate by
//! one reverse pass through cost, sampling, model and policy. [`ParallelStep`] splits
//! the particles into blocks run in parallel; [`McPilco`] optimises a policy with Adam on it, with
//! the reference's monitoring signal, learning-rate and dropout schedule and NaN
//! handling; [`McPilcoTrials`] is its stage, reporting [`McPilcoTrialMetrics`].
#![warn(missing_docs)]

mod metrics;
mod optimizer;
mod parallel;
mod stage;

pub use metrics::McPilcoTrialMetrics;
pub use optimizer::{Acceptance, McPilco, OptimizationReport, Task};
pub use parallel::ParallelStep;
pub use stage::McPilcoTrials;
