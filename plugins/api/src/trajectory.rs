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

    /// The plan's raw inputs as the start of a plan of `steps` steps (`nu` inputs
    /// each): cut to `steps`, or padded with zero controls.
    pub fn warm_start(&self, steps: usize, nu: usize) -> Vec<Vec<f64>> {
        let mut v = self.raw_inputs.clone();
        v.resize(steps, vec![0.0; nu]);
        v
    }

    /// The final total cost.
    pub fn cost(&self) -> f64 {
        self.cost_history.last().copied().unwrap_or(f64::NAN)
    }
}

/// Finds a locally optimal trajectory of a model from a start state.
///
/// # Example
///
/// Gradient descent on the inputs (single shooting, the gradient by one adjoint pass
/// through the model's Jacobians), with backtracking so every iteration lowers the
/// cost; open loop (zero gains), no squashing. Checked by the kit on the exact model
/// of a point mass under a quadratic cost (both as in the examples of
/// [`crate::DynamicsModel`] and [`crate::Cost`]):
///
/// ```
/// use ebpilco_api::model::predict_one;
/// use ebpilco_api::{Cost, DynamicsModel, Observer, Plan, Result, TrajectoryOptimizer};
/// use serde::{Deserialize, Serialize};
/// # use ebpilco_api::model::{batch_rows, not_fitted};
/// # use ebpilco_api::spec::{Bounds, SystemSpec};
/// # use ebpilco_api::{CostExpansion, FitReport, Tape, Transitions};
/// # #[derive(Debug, Clone, Serialize, Deserialize)]
/// # struct RailModel { spec: Option<SystemSpec> }
/// # #[typetag::serde]
/// # impl DynamicsModel for RailModel {
/// #     fn fit(&mut self, spec: &SystemSpec, _: &Transitions, _: &mut dyn Observer) -> Result<FitReport> {
/// #         self.spec = Some(spec.clone()); Ok(FitReport::default())
/// #     }
/// #     fn spec(&self) -> Option<&SystemSpec> { self.spec.as_ref() }
/// #     fn new_tape(&self, _: usize) -> Result<Tape> { Ok(Box::new(())) }
/// #     fn predict(&self, x: &[f64], u: &[f64], _: &mut Tape, mean: &mut [f64], var: &mut [f64]) -> Result<()> {
/// #         let spec = self.spec.as_ref().ok_or_else(|| not_fitted("RailModel"))?;
/// #         let m = batch_rows(spec, x, u, &[mean, var])?;
/// #         for p in 0..m {
/// #             mean[2 * p] = x[2 * p] + 0.05 * x[2 * p + 1] + 0.00125 * u[p];
/// #             mean[2 * p + 1] = x[2 * p + 1] + 0.05 * u[p];
/// #         }
/// #         var.fill(0.0);
/// #         Ok(())
/// #     }
/// #     fn backward(&self, _: &mut Tape, g: &[f64], _: &[f64], d_x: &mut [f64], d_u: &mut [f64]) -> Result<()> {
/// #         for p in 0..d_u.len() {
/// #             d_x[2 * p] = g[2 * p];
/// #             d_x[2 * p + 1] = 0.05 * g[2 * p] + g[2 * p + 1];
/// #             d_u[p] = 0.00125 * g[2 * p] + 0.05 * g[2 * p + 1];
/// #         }
/// #         Ok(())
/// #     }
/// #     fn clone_model(&self) -> Box<dyn DynamicsModel> { Box::new(self.clone()) }
/// # }
/// # #[derive(Debug, Clone, Serialize, Deserialize)]
/// # struct RailCost;
/// # #[typetag::serde]
/// # impl Cost for RailCost {
/// #     fn bind(&mut self, _: &SystemSpec) -> Result<()> { Ok(()) }
/// #     fn value(&self, x: &[f64], u: &[f64]) -> f64 { (x[0] - 1.0).powi(2) + 0.1 * x[1] * x[1] + 0.01 * u[0] * u[0] }
/// #     fn batch_backward(&self, x: &[f64], u: &[f64], d_c: &[f64], d_x: &mut [f64], d_u: &mut [f64]) {
/// #         for (p, g) in d_c.iter().enumerate() {
/// #             d_x[2 * p] += g * 2.0 * (x[2 * p] - 1.0);
/// #             d_x[2 * p + 1] += g * 0.2 * x[2 * p + 1];
/// #             d_u[p] += g * 0.02 * u[p];
/// #         }
/// #     }
/// #     fn expand(&self, x: &[f64], u: &[f64]) -> CostExpansion {
/// #         CostExpansion { value: self.value(x, u), c_x: vec![2.0 * (x[0] - 1.0), 0.2 * x[1]],
/// #             c_u: vec![0.02 * u[0]], c_xx: vec![2.0, 0.0, 0.0, 0.2], c_uu: vec![0.02], c_ux: vec![0.0, 0.0] }
/// #     }
/// #     fn clone_cost(&self) -> Box<dyn Cost> { Box::new(self.clone()) }
/// # }
///
/// #[derive(Debug, Clone, Serialize, Deserialize)]
/// struct Shooting {
///     iterations: usize,
/// }
///
/// impl Shooting {
///     /// States and total cost of raw inputs `v` from `x0`.
///     fn roll(
///         model: &dyn DynamicsModel,
///         cost: &dyn Cost,
///         x0: &[f64],
///         v: &[Vec<f64>],
///     ) -> Result<(Vec<Vec<f64>>, f64)> {
///         let (mut xs, mut total) = (vec![x0.to_vec()], 0.0);
///         for u in v {
///             let x = xs.last().unwrap();
///             total += cost.value(x, u);
///             xs.push(predict_one(model, x, u)?.0);
///         }
///         total += cost.terminal(xs.last().unwrap(), v.first().map_or(0, Vec::len));
///         Ok((xs, total))
///     }
/// }
///
/// #[ebpilco_api::plugin(summary = "single shooting by gradient descent", example = "type = \"Shooting\"\niterations = 50\n")]
/// impl TrajectoryOptimizer for Shooting {
///     fn optimize(
///         &self,
///         model: &dyn DynamicsModel,
///         cost: &dyn Cost,
///         x0: &[f64],
///         steps: usize,
///         initial: Option<&[Vec<f64>]>,
///         _observer: &mut dyn Observer,
///     ) -> Result<Plan> {
///         let (nx, nu) = (x0.len(), model.spec().map_or(0, |s| s.input_dim()));
///         let mut v: Vec<Vec<f64>> = initial.map_or(vec![vec![0.0; nu]; steps], <[_]>::to_vec);
///         let (mut xs, mut j) = Self::roll(model, cost, x0, &v)?;
///         let mut history = vec![j];
///         for _ in 0..self.iterations {
///             // The adjoint pass: λ_T = ∇c_f, g_t = c_u + f_uᵀλ_{t+1}, λ_t = c_x + f_xᵀλ_{t+1}.
///             let mut lambda = cost.expand_terminal(&xs[steps], nu).c_x;
///             let mut grad = vec![vec![0.0; nu]; steps];
///             for t in (0..steps).rev() {
///                 let (e, lin) = (cost.expand(&xs[t], &v[t]), model.linearize(&xs[t], &v[t])?);
///                 for k in 0..nu {
///                     grad[t][k] = e.c_u[k] + (0..nx).map(|i| lin.f_u[i * nu + k] * lambda[i]).sum::<f64>();
///                 }
///                 lambda = (0..nx)
///                     .map(|j| e.c_x[j] + (0..nx).map(|i| lin.f_x[i * nx + j] * lambda[i]).sum::<f64>())
///                     .collect();
///             }
///             // Backtracking: the largest step 2⁻ᵏ·10 that lowers the cost.
///             let mut step = 10.0;
///             while step > 1e-6 {
///                 let tried: Vec<Vec<f64>> = v.iter().zip(&grad)
///                     .map(|(u, g)| u.iter().zip(g).map(|(a, b)| a - step * b).collect())
///                     .collect();
///                 let (xs_new, j_new) = Self::roll(model, cost, x0, &tried)?;
///                 if j_new < j {
///                     (v, xs, j) = (tried, xs_new, j_new);
///                     break;
///                 }
///                 step *= 0.5;
///             }
///             history.push(j);
///         }
///         Ok(Plan {
///             states: xs,
///             inputs: v.clone(),
///             raw_inputs: v,
///             feedforward: vec![vec![0.0; nu]; steps],
///             gains: vec![vec![0.0; nu * nx]; steps],
///             cost_history: history,
///             stop: "iterations".into(),
///         })
///     }
///     fn squash(&self, raw: f64, _lower: f64, _upper: f64) -> f64 {
///         raw
///     }
///     fn unsquash(&self, applied: f64, _lower: f64, _upper: f64) -> f64 {
///         applied
///     }
///     fn clone_optimizer(&self) -> Box<dyn TrajectoryOptimizer> {
///         Box::new(self.clone())
///     }
/// }
///
/// # let spec = SystemSpec { state_names: vec!["p".into(), "p_dot".into()], input_names: vec!["f".into()],
/// #     dt: 0.05, input_bounds: vec![Bounds::symmetric(1.0)], angles: vec![], position_velocity: vec![], chain: None };
/// # let mut model = RailModel { spec: None };
/// # model.fit(&spec, &Transitions::default(), &mut ebpilco_api::observer::Silent).unwrap();
/// // From rest at 0 towards p = 1 over 1 s.
/// let shooting = Shooting { iterations: 30 };
/// let plan = ebpilco_api::testing::check_trajectory_optimizer(&shooting, &model, &RailCost, &[0.0, 0.0], 20);
/// assert!(plan.cost() < 0.6 * plan.cost_history[0], "{:?}", plan.cost_history); // 21 at rest, about 11.3
/// ```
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

impl Clone for Box<dyn TrajectoryOptimizer> {
    fn clone(&self) -> Self {
        self.clone_optimizer()
    }
}
