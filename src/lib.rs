//! # ebpilco
//!
//! Model-based reinforcement learning with Gaussian-process dynamics: EB-MC-PILCO
//! (MC-PILCO policy search warm-started by iLQR on the learned GP model), composed
//! from config files out of plugins.
//!
//! This facade crate re-exports every plugin crate, owns config composition
//! ([`ExperimentConfig`]), CSV input and output ([`table`]), simulation, the
//! experiment statistics ([`repeat`], [`stats`], [`compare`], [`apply`]) and the
//! benchmarks behind the `ebpilco` binary. Because it names every plugin crate,
//! every `typetag` registration is linked into anything that depends on it.
#![warn(missing_docs)]

pub mod apply;
pub mod bench;
pub mod closed_loop;
pub mod compact;
pub mod compare;
pub mod episodes;
pub mod experiment;
pub mod fsutil;
pub mod model_io;
pub mod plan;
pub mod plugins;
pub mod prediction;
pub mod progress;
pub mod repeat;
pub mod run_assets;
pub mod run_folder;
pub mod runner;
pub mod seeds;
pub mod simulation;
pub mod stages;
pub mod stats;
pub mod success;
pub mod synthetic;
pub mod table;

pub use ebpilco_api as api;
pub use ebpilco_costs as costs;
pub use ebpilco_gp as gp;
pub use ebpilco_ilqr as ilqr;
pub use ebpilco_mcpilco as mcpilco;
pub use ebpilco_plants as plants;
pub use ebpilco_policies as policies;
pub use ebpilco_rapier as rapier;
pub use experiment::{ExperimentConfig, ModelTable, PlantTable};
