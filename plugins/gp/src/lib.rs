//! # ebpilco-gp
//!
//! Gaussian-process dynamics models: the squared-exponential ARD kernel of the paper,
//! optionally plus the MC-PILCO reference's polynomial part "P(1)"/"P(2)"
//! ([`kernel`]), the speed-integration model of MC-PILCO ([`SpeedIntegrationGp`]) and
//! the full-state model ([`FullStateGp`]), with
//! - GP inputs taken from the plant's [`ebpilco_api::SystemSpec`] (angles as sin/cos);
//! - hyperparameters fitted by maximum marginal likelihood with analytic gradients
//!   (L-BFGS, or the reference's Adam schedule) ([`fit`]);
//! - the reference's subset-of-data rule, computed incrementally ([`sod`]);
//! - batched prediction over particles with a reverse-mode backward pass and
//!   analytic Jacobians, the `K*Γ⁻¹` product through faer's GEMM, no allocation per
//!   particle or step ([`posterior`]).
#![warn(missing_docs)]

pub mod config;
pub mod ensemble;
pub mod features;
pub mod fit;
mod full_state;
pub mod kernel;
pub mod linalg;
mod model_common;
pub mod posterior;
pub mod sod;
mod speed_integration;

pub use config::GpConfig;
pub use full_state::FullStateGp;
pub use kernel::SeArd;
pub use sod::{Sod, SodMode};
pub use speed_integration::SpeedIntegrationGp;
