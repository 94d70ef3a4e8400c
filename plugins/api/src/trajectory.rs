//! The [`TrajectoryOptimizer`] trait and the [`Plan`] it returns.

use serde::{Deserialize, Serialize};

use crate::cost::Cost;
use crate::error::Result;
use crate::model::DynamicsModel;
use crate::observer::Observer;
use crate::spec::SystemSpec;

/// An optimised open-loop trajectory with its local feedback law.
///
/// Inputs come in two forms: `raw_inputs` are the optimiser's decision variables
/// `v_t`, `inputs` are what is applied, `u_t = s(v_t)` (the squashing of the
/// optimiser; identical when it does not squash). The feedback acts on the raw input:
/// `v = v*_t + K_t (x − x*_t)`, `u = s(v)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Nominal states `x*_0 … x*_T` (`T + 1` rows).
    pub states: Vec<Vec<f64>>,
    /// Applied (squashed) nominal inputs `u*_0 … u*_{T−1}`.
    pub inputs: Vec<Vec<f64>>,
    /// Raw (unsquashed) nominal inputs `v*_t`.
    pub raw_inputs: Vec<Vec<f64>>,
    /// Feedforward terms `k_t` of the last backward pass (`nu` each).
    pub feedforward: Vec<Vec<f64>>,
    /// Feedback gains `K_t` (`nu × nx`, row-major).
    pub gains: Vec<Vec<f64>>,
    /// Total cost after each iteration (index 0: the initial trajectory).
    pub cost_history: Vec<f64>,
    /// Why the optimiser stopped (free text, e.g. "converged", "max iterations").
    pub stop: String,
}

impl Plan {
    /// Number of control steps `T`.
    pub fn steps(&self) -> usize {
        self.inputs.len()
    }

    /// Optimiser iterations that produced the plan (`cost_history` minus its
    /// initial entry).
    pub fn iterations(&self) -> usize {
        self.cost_history.len().saturating_sub(1)
    }

    /// The final total cost.
    pub fn cost(&self) -> f64 {
        self.cost_history.last().copied().unwrap_or(f64::NAN)
    }
}

/// Finds a locally optimal trajectory of a model from a start state.
#[typetag::serde(tag = "type")]
pub trait TrajectoryOptimizer: std::fmt::Debug + Send + Sync {
    /// Optimises `steps` inputs from `x0` on the model's mean dynamics under `cost`
    /// (running cost for `t < T`, terminal cost at `T`). `initial` gives starting raw
    /// inputs (`steps` rows); `None` starts from zero.
    fn optimize(
        &self,
        model: &dyn DynamicsModel,
        cost: &dyn Cost,
        x0: &[f64],
        steps: usize,
        initial: Option<&[Vec<f64>]>,
        observer: &mut dyn Observer,
    ) -> Result<Plan>;

    /// Checks the optimiser's settings, and those that depend on the plant (one input
    /// weight per input, say) against `spec`, so that a config is refused on load
    /// rather than at the first plan. Errors name the key. Default: nothing to check.
    fn check(&self, _spec: &SystemSpec) -> Result<()> {
        Ok(())
    }

    /// The map from raw to applied input used by this optimiser for input bounds
    /// `[lower, upper]` (identity when it does not squash).
    fn squash(&self, raw: f64, lower: f64, upper: f64) -> f64;

    /// The inverse of [`Self::squash`], for applied values strictly inside the bounds.
    fn unsquash(&self, applied: f64, lower: f64, upper: f64) -> f64;

    /// Whether [`Self::squash`] is a real squashing (not the identity).
    fn squashes(&self) -> bool {
        (self.squash(0.5, -1.0, 1.0) - 0.5).abs() > 1e-12
    }

    /// A boxed copy.
    fn clone_optimizer(&self) -> Box<dyn TrajectoryOptimizer>;
}
