//! [`UrdfPlantConfig`]: the `[plant]` table of a [`UrdfPlant`](crate::UrdfPlant).

use std::collections::BTreeMap;
use std::path::PathBuf;

use ebpilco_api::{Error, Result};
use serde::{Deserialize, Serialize};

/// Default sample time in seconds.
pub const DEFAULT_DT: f64 = 0.05;

/// Default number of internal rapier substeps per sample time (of the coarse
/// solution when `richardson` is on; see [`UrdfPlantConfig::richardson`]).
///
/// With extrapolation on, 25 keeps the cart-pole within 3e-3 of an exact solution
/// of its ODE on every state entry over 3 s of random ±10 N inputs (worst of seven
/// seeds; 5e-4 for seed 42) at about 9 ms per 3 s rollout in release builds. Plain
/// rapier needs 100 substeps for the same cost and is then off by up to 5e-2.
pub const DEFAULT_SUBSTEPS: usize = 25;

/// Default gravitational acceleration in m/s², along the URDF's −z.
pub const DEFAULT_GRAVITY: f64 = 9.81;

/// Largest accepted `substeps`: more than this is almost certainly a typo, and
/// would make a single step take seconds.
pub const MAX_SUBSTEPS: usize = 100_000;

/// Configuration of a [`UrdfPlant`](crate::UrdfPlant): which URDF to load, how its
/// joints map onto the state and the inputs, and how finely to simulate.
///
/// Only `urdf` is required. Serialising gives back the table as written (with the
/// defaults of `dt`, `substeps` and `gravity` filled in), so it rebuilds the same
/// plant from the same file. (A serialised [`UrdfPlant`](crate::UrdfPlant) writes
/// `urdf` as the absolute path it read instead, except in a run folder, which keeps
/// a copy of the URDF and names it relatively.)
///
/// ```toml
/// [plant]
/// type = "UrdfPlant"
/// urdf = "cartpole.urdf"            # relative to this config file
/// joints = ["cart", "pole"]
/// state_names = ["p", "p_dot", "theta", "theta_dot"]
/// actuated = ["cart"]
/// input_names = ["u"]
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UrdfPlantConfig {
    /// The URDF file, as written in the config. A relative path is resolved against
    /// the directory of the config file while it is loaded (against the working
    /// directory otherwise); the path is stored as written, but a built
    /// [`UrdfPlant`](crate::UrdfPlant) serialises the absolute path it read.
    pub urdf: PathBuf,

    /// The movable (prismatic, revolute and continuous) joints in state order. Must
    /// name every movable joint of the URDF exactly once. Default: all of them in
    /// tree order, depth first from the root link, children in file order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints: Option<Vec<String>>,

    /// Names of the `2 n` state entries. The state is interleaved per joint: for
    /// each joint `j` of `joints`, its position `q_j` (m or rad, URDF sign
    /// convention) then its velocity `q̇_j`, i.e. `[q_1, q̇_1, q_2, q̇_2, ...]`. For
    /// the cart-pole that is `[p, p_dot, theta, theta_dot]`, like the ODE plant.
    /// Default: `<joint>` and `<joint>_dot` for each joint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_names: Option<Vec<String>>,

    /// The joints driven by the inputs, one input each, in input order: a force in
    /// N on a prismatic joint, a torque in N·m on a revolute one, acting along the
    /// joint's URDF axis. Default: the first joint of `joints`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actuated: Option<Vec<String>>,

    /// Names of the inputs, one per actuated joint. Default: `<joint>_effort`
    /// (state and input names must differ, so the bare joint name is taken).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_names: Option<Vec<String>>,

    /// Input bound per actuated joint (`joint = max`): inputs are saturated into
    /// `[-max, max]`. Default: the joint's `<limit effort>` in the URDF. One of the
    /// two must give a finite positive value for every actuated joint.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub effort_limits: BTreeMap<String, f64>,

    /// Viscous damping per joint (`joint = coefficient`, N·s/m or N·m·s/rad),
    /// overriding the URDF's `<dynamics damping>` (default 0 when absent).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub damping: BTreeMap<String, f64>,

    /// Sample time in seconds: each `step` holds the input for `dt`.
    #[serde(default = "default_dt")]
    pub dt: f64,

    /// Internal rapier substeps per `dt` (rapier's `num_solver_iterations`). rapier
    /// integrates with semi-implicit Euler, which is first order: halving the substep
    /// halves the error. With `richardson` on, this is the coarse solution's count
    /// and each step costs `3 · substeps` substeps.
    #[serde(default = "default_substeps")]
    pub substeps: usize,

    /// Richardson extrapolation: each step is simulated twice from the same state,
    /// with `substeps` and with `2 · substeps`, and the plant moves to
    /// `2 · fine − coarse`. rapier's semi-implicit Euler is first order; the
    /// combination cancels the first-order error term, so the error falls with the
    /// square of the substep. For the cart-pole under random ±10 N inputs (3 s) the
    /// worst state error is 5e-2 with 100 plain substeps (10 ms) but 3e-3 with 25
    /// extrapolated ones (75 substeps of work, 9 ms). Off: one plain rapier solution
    /// with `substeps` per step. Joint limits and dry friction are not smooth, so
    /// while they act the extrapolation gains less (it stays as good as plain rapier).
    #[serde(default = "default_richardson")]
    pub richardson: bool,

    /// Gravitational acceleration in m/s², pointing along the URDF's −z axis.
    #[serde(default = "default_gravity")]
    pub gravity: f64,
}

fn default_dt() -> f64 {
    DEFAULT_DT
}

fn default_substeps() -> usize {
    DEFAULT_SUBSTEPS
}

fn default_richardson() -> bool {
    true
}

fn default_gravity() -> f64 {
    DEFAULT_GRAVITY
}

impl UrdfPlantConfig {
    /// A config for `urdf` with every optional field at its default.
    pub fn new(urdf: impl Into<PathBuf>) -> Self {
        UrdfPlantConfig {
            urdf: urdf.into(),
            joints: None,
            state_names: None,
            actuated: None,
            input_names: None,
            effort_limits: BTreeMap::new(),
            damping: BTreeMap::new(),
            dt: DEFAULT_DT,
            substeps: DEFAULT_SUBSTEPS,
            richardson: true,
            gravity: DEFAULT_GRAVITY,
        }
    }

    /// Checks the numeric fields that do not depend on the URDF.
    pub(crate) fn check_numbers(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(Error::invalid(
                "UrdfPlant `dt`",
                format!("must be a positive number of seconds, got {}", self.dt),
            ));
        }
        if !(1..=MAX_SUBSTEPS).contains(&self.substeps) {
            return Err(Error::invalid(
                "UrdfPlant `substeps`",
                format!("must be between 1 and {MAX_SUBSTEPS}, got {}", self.substeps),
            ));
        }
        if !self.gravity.is_finite() {
            return Err(Error::invalid(
                "UrdfPlant `gravity`",
                format!("must be a finite number of m/s², got {}", self.gravity),
            ));
        }
        for (joint, &d) in &self.damping {
            if !(d.is_finite() && d >= 0.0) {
                return Err(Error::invalid(
                    format!("UrdfPlant `damping.{joint}`"),
                    format!("must be a finite non-negative coefficient, got {d}"),
                ));
            }
        }
        for (joint, &e) in &self.effort_limits {
            if !(e.is_finite() && e > 0.0) {
                return Err(Error::invalid(
                    format!("UrdfPlant `effort_limits.{joint}`"),
                    format!("must be a finite positive bound, got {e}"),
                ));
            }
        }
        Ok(())
    }
}
