//! [`Ilqr`]'s config table and its checks.

use ebpilco_api::{Error, Result};
use serde::{Deserialize, Serialize};

/// iLQR with tanh input squashing — the trajectory optimiser of GP-iLQR.
///
/// Minimises `J = Σ_{t<T} c(x_t, s(v_t)) + ½ Σ_t v_tᵀ R v_t + c_f(x_T)` over the raw
/// inputs `v_t` on the model's mean dynamics. Each iteration runs a backward pass
/// (the `Q`-function expansion, `Q_vv` regularised through its eigendecomposition:
/// eigenvalues `λ < γ` become `max(|λ|, γ)`) and a forward rollout with backtracking
/// on the step `α`, accepted as soon as the total cost decreases.
///
/// Regularisation: `γ` starts at `gamma_init`; it is multiplied by `gamma_factor`
/// when the backward pass fails (non-finite values) or no step `α ≥ alpha_min`
/// lowers the cost, and divided by it (down to `gamma_min`) after every successful
/// iteration. Small `γ` gives Newton steps on the local quadratic model; large `γ`
/// gives short gradient steps.
///
/// Stops ([`ebpilco_api::Plan::stop`]) with `"converged"` when an accepted step lowers
/// `J` by less than `tolerance` relative (or, after a failed line search, the backward
/// pass predicts less than that), `"max iterations"` after `max_iterations`, or
/// `"no improvement: regularisation exceeded gamma_max"` when `γ` would exceed
/// `gamma_max`.
///
/// `initial = None` starts from zero raw inputs (zero force for symmetric bounds).
/// Model errors propagate; non-finite Jacobians or cost expansions are errors; a
/// line-search candidate whose rollout leaves the finite numbers is merely rejected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ilqr {
    /// Most iterations (backward pass + line search) to run (default 200: the cart-pole
    /// swing-up converges in about 140).
    pub max_iterations: usize,
    /// Relative cost decrease below which the optimiser has converged (default 1e-6).
    pub tolerance: f64,
    /// Squash raw inputs into the input bounds with `s(v) = c + h tanh((v − c)/h)`
    /// (default true). When false the applied input is the raw one and the model (or
    /// the plant) saturates it.
    pub squash: bool,
    /// Diagonal of `R ≥ 0`, the cost `½ vᵀ R v` of the raw inputs (default `[1e-3]`,
    /// the paper's R): one value for all inputs, or one per input.
    pub r_unsquashed: Vec<f64>,
    /// Backtracking factor `α_f` of the line search, in (0, 1) (default 0.5).
    pub alpha_factor: f64,
    /// Smallest step `α_min` tried before the line search gives up, in (0, 1]
    /// (default 1e-4).
    pub alpha_min: f64,
    /// Initial regularisation `γ` (default 1e-6).
    pub gamma_init: f64,
    /// Factor by which `γ` is raised after a failure and lowered after a success,
    /// > 1 (default 10).
    pub gamma_factor: f64,
    /// Floor of `γ`, > 0 (default 1e-6): `Q_vv`'s eigenvalues are at least this.
    pub gamma_min: f64,
    /// Ceiling of `γ` (default 1e10): raising it beyond stops the optimiser.
    pub gamma_max: f64,
    /// Steps of a virtual tail after the plan's last step (default 0: none): the
    /// backward pass starts from the terminal cost's curvature carried through that
    /// many steps of the Riccati recursion on the last step's linearisation, as if the
    /// plan went on holding its final state. A finite-horizon plan's feedback gains
    /// otherwise fade over its last second or so (nothing is left to balance for),
    /// and a controller or a policy copied from it holds a goal only weakly at the
    /// end. The nominal trajectory, its length and its cost are unchanged: only the
    /// quadratic model of the cost-to-go at the end is.
    #[serde(skip_serializing_if = "is_zero")]
    pub tail_steps: usize,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

impl Default for Ilqr {
    fn default() -> Self {
        Ilqr {
            max_iterations: 200,
            tolerance: 1e-6,
            squash: true,
            r_unsquashed: vec![1e-3],
            alpha_factor: 0.5,
            alpha_min: 1e-4,
            gamma_init: 1e-6,
            gamma_factor: 10.0,
            gamma_min: 1e-6,
            gamma_max: 1e10,
            tail_steps: 0,
        }
    }
}

impl Ilqr {
    /// Checks the config on its own; errors name the offending key.
    pub fn check(&self) -> Result<()> {
        let finite = |key: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(Error::invalid(key, format!("must be a finite number, got {v}")))
            }
        };
        finite("tolerance", self.tolerance)?;
        if self.tolerance < 0.0 {
            return Err(Error::invalid(
                "tolerance",
                format!("must be non-negative, got {}", self.tolerance),
            ));
        }
        if self.r_unsquashed.is_empty() {
            return Err(Error::invalid(
                "r_unsquashed",
                "needs one value, or one per input",
            ));
        }
        if let Some(r) = self.r_unsquashed.iter().find(|r| !(r.is_finite() && **r >= 0.0)) {
            return Err(Error::invalid(
                "r_unsquashed",
                format!("entries must be finite and non-negative, got {r}"),
            ));
        }
        finite("alpha_factor", self.alpha_factor)?;
        if !(self.alpha_factor > 0.0 && self.alpha_factor < 1.0) {
            return Err(Error::invalid(
                "alpha_factor",
                format!("must lie in (0, 1), got {}", self.alpha_factor),
            ));
        }
        if !(self.alpha_min > 0.0 && self.alpha_min <= 1.0) {
            return Err(Error::invalid(
                "alpha_min",
                format!("must lie in (0, 1], got {}", self.alpha_min),
            ));
        }
        for (key, v) in [
            ("gamma_init", self.gamma_init),
            ("gamma_min", self.gamma_min),
            ("gamma_max", self.gamma_max),
        ] {
            finite(key, v)?;
            if v <= 0.0 {
                return Err(Error::invalid(key, format!("must be positive, got {v}")));
            }
        }
        finite("gamma_factor", self.gamma_factor)?;
        if self.gamma_factor <= 1.0 {
            return Err(Error::invalid(
                "gamma_factor",
                format!("must exceed 1, got {}", self.gamma_factor),
            ));
        }
        if self.gamma_min > self.gamma_max {
            return Err(Error::invalid(
                "gamma_max",
                format!("{} is below gamma_min = {}", self.gamma_max, self.gamma_min),
            ));
        }
        if !(self.gamma_min..=self.gamma_max).contains(&self.gamma_init) {
            return Err(Error::invalid(
                "gamma_init",
                format!(
                    "{} lies outside [gamma_min, gamma_max] = [{}, {}]",
                    self.gamma_init, self.gamma_min, self.gamma_max
                ),
            ));
        }
        Ok(())
    }

    /// `R`'s diagonal for `nu` inputs: the single value broadcast, or the list.
    pub(crate) fn input_weights(&self, nu: usize) -> Result<Vec<f64>> {
        match self.r_unsquashed.len() {
            1 => Ok(vec![self.r_unsquashed[0]; nu]),
            n if n == nu => Ok(self.r_unsquashed.clone()),
            n => Err(Error::invalid(
                "r_unsquashed",
                format!("has {n} entries for {nu} inputs: give one value or one per input"),
            )),
        }
    }
}
