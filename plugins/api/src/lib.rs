//! # ebpilco-api
//!
//! The plugin API of ebpilco: the traits every plugin implements, the data types they
//! exchange, config composition (TOML tables that become `typetag` plugins) and the
//! conformance test kit ([`testing`]).
//!
//! Plugin crates depend on this crate only, never on each other; the root package
//! `ebpilco` links them all together.
//!
//! | trait | what it is | implementations |
//! |---|---|---|
//! | [`Plant`] | the system being controlled ("the real robot") | `CartPoleOde`, `UrdfPlant` |
//! | [`DynamicsModel`] | one-step dynamics with variance and derivatives | `SpeedIntegrationGp`, `FullStateGp`, `CartPoleOde`, `PlantModel` |
//! | [`Cost`] | per-step cost with batched gradients and quadratic expansions | `SaturatingCost`, `TipCost`, `SumCost`, `IlqrCost` |
//! | [`TrajectoryOptimizer`] | a locally optimal plan with feedback gains | `Ilqr` |
//! | [`Policy`] | a controller; differentiable ones are optimised through the particles | `RbfPolicy`, `TimeVaryingLinear` |
//! | [`Stage`] | one phase of a learning algorithm, run for some trials | `RandomExploration`, `IlqrExploration`, `PretrainPolicy`, `McPilcoTrials` |
//!
//! Each trait's documentation has an example implementation that passes its check in
//! the conformance kit. Solvers report through one [`Observer`] trait; [`optim`] has
//! the shared L-BFGS and Adam, and [`particles`] the particle simulation of a policy on
//! a model (with its reverse pass) that policy search, predictions and pretraining
//! share. A stage reports its per-trial numbers as typed [`metrics`].
#![warn(missing_docs)]

pub mod config;
pub mod cost;
pub mod differences;
pub mod error;
pub mod fastexp;
pub mod kinematics;
pub mod memory;
pub mod metrics;
pub mod model;
pub mod observer;
pub mod optim;
pub mod particles;
pub mod plant;
pub mod policy;
pub mod registry;
pub mod rollout;
pub mod simd;
pub mod spec;
pub mod squash;
pub mod stage;
pub mod testing;
pub mod trajectory;

pub use cost::{Cost, CostExpansion};
pub use error::{Error, Result};
pub use metrics::{Details, TrialMetrics};
pub use model::{DynamicsModel, FitReport, Linearization, Tape, Transitions};
pub use observer::{Observer, Progress};
pub use plant::{Plant, rollout};
pub use policy::{BayesianPretrain, Demonstrations, Dropout, Policy, PretrainMethod, PretrainReport};
pub use registry::PluginInfo;
pub use rollout::{Rollout, RolloutSettings};
pub use spec::{Bounds, PositionVelocity, SystemSpec};
pub use stage::{Preparation, Shared, Stage, Tables, TrialContext, TrialOutput};
pub use trajectory::{Plan, TrajectoryOptimizer};

/// The one registration of a plugin: `typetag`'s and ebpilco's registry from one
/// attribute on the trait impl (see [`registry`]).
pub use ebpilco_macros::plugin;

/// Re-exported so that [`plugin`] works in crates that do not depend on
/// `inventory` themselves.
#[doc(hidden)]
pub use inventory;
