//! # ebpilco-costs
//!
//! The three cost functions of the EB-MC-PILCO paper as [`ebpilco_api::Cost`] plugins:
//!
//! | type | formula | used for |
//! |---|---|---|
//! | [`SaturatingCost`] | `1 − exp(−Σ ((|x_i| or x_i) − target_i)² / ℓ_i²)` | MC-PILCO's policy cost |
//! | [`IlqrCost`] | `1 − exp(−(x − x_d)ᵀ Q⁻¹ (x − x_d)) + ½ ũᵀ R̃ ũ` | the GP-iLQR planner |
//! | [`TipCost`] | `1 − exp(−½ d² / σ²)`, `d` = a link point to its goal, by forward kinematics | reporting (PILCO's cost), any planar robot |
//!
//! All three saturate at 1 far from the target, so a single bad particle or a long
//! excursion cannot dominate a sum of costs. Every derivative is exact (written out by
//! hand from the formulas) and checked against finite differences by
//! [`ebpilco_api::testing::check_cost`].
//!
//! None has defaults that stand for one robot: every target, scale and entry is written
//! in the config. [`TipCost`] takes its geometry from the plant's kinematic chain when
//! it is bound to the plant's spec ([`ebpilco_api::Cost::bind`]).
#![warn(missing_docs)]

mod common;
mod ilqr_cost;
mod saturating;
mod tip;

pub use ilqr_cost::IlqrCost;
pub use saturating::SaturatingCost;
pub use tip::TipCost;
