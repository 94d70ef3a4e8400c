//! # ebpilco-plants
//!
//! Analytic ODE plants. [`CartPoleOde`] is the cart-pole of the MC-PILCO reference
//! implementation, which the EB-MC-PILCO paper uses for all its experiments.
//!
//! Right-hand sides are written once, generic over the scalar type
//! ([`num_dual::DualNum`]), so the same code gives values (with `f64`) and exact
//! derivatives (with dual numbers): see [`CartPoleOde::jacobians`]. The cart-pole is
//! also an [`ebpilco_api::DynamicsModel`]: the known model, for iLQR on the true system.
//! [`PlantModel`] makes any plant (a URDF robot too) such a model, with Jacobians by
//! differences.
#![warn(missing_docs)]

mod cartpole;
mod cartpole_model;
mod integrate;
mod plant_model;

pub use cartpole::{CartPoleOde, CartPoleParams};
pub use integrate::rk4_step;
pub use plant_model::PlantModel;
