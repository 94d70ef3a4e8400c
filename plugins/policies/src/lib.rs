//! # ebpilco-policies
//!
//! Policies: [`RbfPolicy`], MC-PILCO's squashed RBF network, and
//! [`TimeVaryingLinear`], the feedback-compensated iLQR controller of the paper's
//! exploration; [`pretrain`], fitting the RBF policy to demonstrations (least
//! squares or the paper's marginal-likelihood objective).
#![warn(missing_docs)]

pub mod pretrain;
pub mod pretrain_kernels;
mod rbf;
mod rbf_batch;
mod time_varying_linear;

pub use rbf::{RbfParameters, RbfPolicy};
pub use time_varying_linear::TimeVaryingLinear;
