//! # ebpilco-rapier
//!
//! [`UrdfPlant`]: any planar chain of prismatic and revolute/continuous joints,
//! read from a URDF file with `urdf-rs` and simulated with `rapier2d-f64` as a
//! reduced-coordinate multibody (joint coordinates are the state, so no drift
//! between links and no constraint stabilisation).
//!
//! ```toml
//! [plant]
//! type = "UrdfPlant"
//! urdf = "cartpole.urdf"                    # relative to the config file
//! joints = ["cart", "pole"]                 # state order
//! state_names = ["p", "p_dot", "theta", "theta_dot"]
//! actuated = ["cart"]                       # one input per joint
//! input_names = ["u"]
//! ```
//!
//! ## Mapping
//! - The URDF x–z plane is the plane of motion (rapier's (X, Y) = (x, z)); gravity
//!   points along −z. Hinge axes must be ±y, slider axes must lie in the plane, and
//!   joint origins may only pitch (rotate about y). Offsets along y are dropped.
//! - The root link is welded to the world; fixed joints weld their child onto the
//!   parent body (its mass is added there, or dropped if that is the world).
//! - Joint coordinates are reported in URDF convention: a hinge with
//!   `axis="0 -1 0"` turns counter-clockwise in the (x, z) view for positive angles,
//!   one with `axis="0 1 0"` clockwise.
//! - `<dynamics damping>` is viscous damping and `<dynamics friction>` dry friction on
//!   the joint coordinate; `<limit lower upper>` limits revolute and prismatic joints
//!   (rapier's limits are soft, they may be overshot slightly); `<limit effort>`
//!   bounds the input.
//! - Inputs are generalised forces held for one sample time (zero-order hold).
//!
//! ## Accuracy
//! rapier integrates with semi-implicit Euler, so its error is first order in the
//! substep `dt / substeps`. By default each step is therefore simulated twice, with
//! 25 and 50 substeps, and Richardson-extrapolated (`2 · fine − coarse`), which
//! makes it second order: the cart-pole stays within 3e-3 of the exact solution of
//! its ODE over 3 s of random ±10 N inputs, at about 9 ms per 3 s rollout in release
//! builds (plain rapier at 100 substeps: up to 5e-2, 10 ms). `richardson = false`
//! gives plain rapier.
#![warn(missing_docs)]

pub mod config;
mod layout;
mod model;
mod planar;
mod plant;
mod tree;
mod world;

pub use config::{DEFAULT_DT, DEFAULT_GRAVITY, DEFAULT_SUBSTEPS, UrdfPlantConfig};
pub use plant::UrdfPlant;
