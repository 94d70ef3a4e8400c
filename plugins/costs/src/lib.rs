//! # ebpilco-costs
//!
//! The cost functions of the EB-MC-PILCO paper as [`ebpilco_api::Cost`] plugins, and
//! their weighted sum:
//!
//! | type | formula | used for |
//! |---|---|---|
//! | [`SaturatingCost`] | `1 − exp(−Σ ((|x_i| or x_i) − target_i)² / ℓ_i²)` | MC-PILCO's policy cost |
//! | [`IlqrCost`] | `1 − exp(−(x − x_d)ᵀ Q⁻¹ (x − x_d)) + ½ ũᵀ R̃ ũ` | the GP-iLQR planner |
//! | [`TipCost`] | `1 − exp(−½ d² / σ²)`, `d` = a link point to its goal, by forward kinematics | reporting (PILCO's cost), any planar robot |
//! | [`SumCost`] | `Σ_k w_k c_k` | tasks one cost describes loosely (a tip and an elbow) |
//!
//! The three saturate at 1 far from the target, so a single bad particle or a long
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
mod sum;
mod tip;

pub use ilqr_cost::IlqrCost;
pub use saturating::SaturatingCost;
pub use sum::{SumCost, Term};
pub use tip::TipCost;
