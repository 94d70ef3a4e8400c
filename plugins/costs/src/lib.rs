//! # ebpilco-costs
//!
//! The three cost functions of the EB-MC-PILCO paper as [`ebpilco_api::Cost`] plugins:
//!
//! | type | formula | used for |
//! |---|---|---|
//! | [`SaturatingCost`] | `1 − exp(−Σ ((|x_i| or x_i) − target_i)² / ℓ_i²)` | MC-PILCO's policy cost |
//! | [`IlqrCost`] | `1 − exp(−(x − x_d)ᵀ Q⁻¹ (x − x_d)) + ½ ũᵀ R̃ ũ` | the GP-iLQR planner |
//! | [`PilcoTipCost`] | `1 − exp(−½ d² / σ²)`, `d` = pole tip to upright tip | reporting (PILCO's cost) |
//!
//! All three saturate at 1 far from the target, so a single bad particle or a long
//! excursion cannot dominate a sum of costs. Every derivative is exact (written out by
//! hand from the formulas) and checked against finite differences by
//! [`ebpilco_api::testing::check_cost`].
//!
//! The defaults are the paper's cart-pole settings (state `[p, ṗ, θ, θ̇]`, θ = 0 hanging
//! down, θ = π upright).
#![warn(missing_docs)]

mod common;
mod ilqr_cost;
mod pilco_tip;
mod saturating;

pub use ilqr_cost::IlqrCost;
pub use pilco_tip::PilcoTipCost;
pub use saturating::SaturatingCost;
