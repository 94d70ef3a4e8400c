//! # ebpilco-policies
//!
//! Policies: [`RbfPolicy`], MC-PILCO's squashed RBF network, and
//! [`TimeVaryingLinear`], the feedback-compensated iLQR controller of the paper's
//! exploration.
#![warn(missing_docs)]

mod rbf;
mod time_varying_linear;

pub use rbf::{RbfParameters, RbfPolicy};
pub use time_varying_linear::TimeVaryingLinear;
