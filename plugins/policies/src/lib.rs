//! # ebpilco-policies
//!
//! Policies: [`TimeVaryingLinear`], the feedback-compensated iLQR controller of the
//! paper's exploration.
#![warn(missing_docs)]

mod time_varying_linear;

pub use time_varying_linear::TimeVaryingLinear;
