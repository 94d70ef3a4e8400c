//! # ebpilco-ilqr
//!
//! [`Ilqr`]: iterative LQR (Li & Todorov) on the mean of any
//! [`ebpilco_api::DynamicsModel`] under any [`ebpilco_api::Cost`], as used by the
//! EB-MC-PILCO paper to explore with GP models.
//!
//! - The decision variables are raw inputs `v_t`; the applied inputs are
//!   `u_t = s(v_t)` with the tanh squashing of [`Squashing`], so every plan respects
//!   the input bounds (the paper's *Input Constraints*).
//! - The total cost is `J = Σ_t c(x_t, u_t) + ½ Σ_t v_tᵀ R v_t + c_f(x_T)`: the
//!   [`ebpilco_api::Cost`] prices the applied input, `R` (`r_unsquashed`) the raw one.
//! - Each iteration linearises the model along the nominal trajectory
//!   (`model.linearize`), expands the cost (`cost.expand`), runs the backward pass
//!   with an eigenvalue-regularised `Q_vv`, and a backtracking forward rollout with
//!   the feedback law `v̂_t = v_t + α k_t + K_t (x̂_t − x_t)`.
//!
//! The returned [`ebpilco_api::Plan`] carries the gains `K_t` of a backward pass
//! around the returned nominal trajectory, for the paper's feedback compensation.
#![warn(missing_docs)]

mod backward;
mod config;
mod eigen;
mod expansion;
mod forward;
mod linalg;
mod solve;
mod squash;

pub use config::Ilqr;
pub use squash::Squashing;
