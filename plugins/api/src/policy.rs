//! The [`Policy`] trait: a controller `u = π(x, t)`, optionally differentiable.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::Tape;
use crate::observer::Observer;
use crate::optim::Lbfgs;
use crate::spec::SystemSpec;

/// Dropout of a policy's hidden units during optimisation: each unit of each
/// particle is dropped with probability `p` (survivors scaled by `1/(1−p)`), a fresh
/// mask per call.
pub struct Dropout<'a> {
    /// Drop probability.
    pub p: f64,
    /// Where the masks come from.
    pub rng: &'a mut ChaCha8Rng,
}

/// Demonstrations to pretrain a policy on: states and the inputs a teacher applied
/// there (applied, i.e. squashed, values inside the input bounds), row-major
/// `N × nx` and `N × nu`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Demonstrations {
    /// State dimension.
    pub nx: usize,
    /// Input dimension.
    pub nu: usize,
    /// States, `N × nx`.
    pub states: Vec<f64>,
    /// Applied inputs, `N × nu`.
    pub inputs: Vec<f64>,
}

impl Demonstrations {
    /// An empty set for `nx` states and `nu` inputs.
    pub fn new(nx: usize, nu: usize) -> Self {
        Demonstrations {
            nx,
            nu,
            ..Default::default()
        }
    }

    /// Number of (state, input) pairs.
    pub fn len(&self) -> usize {
        self.states.len() / self.nx.max(1)
    }

    /// Whether there are no pairs.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Appends one pair.
    pub fn push(&mut self, x: &[f64], u: &[f64]) {
        debug_assert!(x.len() == self.nx && u.len() == self.nu);
        self.states.extend_from_slice(x);
        self.inputs.extend_from_slice(u);
    }
}

/// How [`Policy::pretrain`] fits the demonstrations (the paper's "Pretraining").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "snake_case", deny_unknown_fields)]
pub enum PretrainMethod {
    /// Exact least squares of the linear output weights on the unsquashed inputs,
    /// the basis (centres, lengthscales) kept as initialised.
    Mse,
    /// The paper's marginal-likelihood objective over the weight prior
    /// `w ~ N(μ_w, Σ_w)`, the regulariser `σ_π` and the basis parameters; then
    /// `w = μ_w`.
    Bayesian(BayesianPretrain),
}

/// Settings of [`PretrainMethod::Bayesian`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BayesianPretrain {
    /// The minimiser (L-BFGS with exact gradients).
    pub optimizer: Lbfgs,
    /// Weight of `log|Γ_π|` in the objective `½ eᵀΓ_π⁻¹e + c·log|Γ_π|`. The paper
    /// writes `c = 1`; the textbook negative log marginal likelihood has `c = ½`.
    pub logdet_weight: f64,
    /// Lower bound on `σ_π` as a fraction of the targets' standard deviation (keeps
    /// `Γ_π` well conditioned; the paper adds `σ_π` "for numerical stability").
    pub min_noise_fraction: f64,
    /// Start the basis on the data: centres at evenly spaced demonstrations,
    /// lengthscales at the demonstrations' spread per policy input. The policy's own
    /// initialisation (MC-PILCO's, centres within ±π and lengthscales 1) leaves a
    /// swing-up's large velocities where no basis function reaches, and the
    /// objective's gradient cannot pull centres that see no data.
    pub basis_from_data: bool,
    /// Standard deviation of the weak zero-mean prior on `μ_w`, as a multiple of the
    /// targets' standard deviation (it makes `μ_w` unique when basis functions see no
    /// data, and keeps the weights from large cancelling values).
    pub mean_prior_std: f64,
    /// Dropout probability `p` the pretrained policy will be optimised with. With
    /// `p > 0` the fit adds the expected extra squared error of dropout masks on the
    /// basis activations, `p/(1−p) Σ_i μ_i² ‖φ_i‖²` (scaled as the data term, by
    /// `σ_π⁻²`), so the weights cannot rely on cancelling values that dropout breaks.
    /// 0 (default): the paper's objective alone. Measured on the cart-pole: even
    /// `p = 0.01` drives `μ_w` towards 0 (input RMSE 3.7 N), because `Σ_w` then explains
    /// the demonstrations at no cost to the ridge — so the EB configs keep 0.
    pub dropout: f64,
}

impl Default for BayesianPretrain {
    fn default() -> Self {
        BayesianPretrain {
            optimizer: Lbfgs {
                max_iterations: 300,
                value_tolerance: 1e-9,
                ..Lbfgs::default()
            },
            logdet_weight: 1.0,
            min_noise_fraction: 1e-2,
            basis_from_data: true,
            mean_prior_std: 10.0,
            dropout: 0.0,
        }
    }
}

impl BayesianPretrain {
    /// Checks the settings; an error names the first key that breaks its rule.
    pub fn check(&self) -> Result<()> {
        crate::error::first_broken_rule(
            "bayesian",
            &[
                (
                    "logdet_weight",
                    self.logdet_weight > 0.0 && self.logdet_weight.is_finite(),
                    "a finite number > 0",
                    self.logdet_weight.to_string(),
                ),
                (
                    "min_noise_fraction",
                    self.min_noise_fraction > 0.0 && self.min_noise_fraction < 1.0,
                    "in (0, 1)",
                    self.min_noise_fraction.to_string(),
                ),
                (
                    "mean_prior_std",
                    self.mean_prior_std > 0.0 && self.mean_prior_std.is_finite(),
                    "a finite number > 0",
                    self.mean_prior_std.to_string(),
                ),
                (
                    "dropout",
                    (0.0..1.0).contains(&self.dropout),
                    "in [0, 1)",
                    self.dropout.to_string(),
                ),
            ],
        )
    }
}

/// What a pretraining did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PretrainReport {
    /// Number of demonstration pairs.
    pub points: usize,
    /// The final objective (sum of squared unsquashed residuals for MSE, the
    /// marginal-likelihood objective for Bayesian).
    pub objective: f64,
    /// Optimiser iterations (0 for a closed-form fit).
    pub iterations: usize,
    /// Root mean square of `π(x_i) − u_i` over the demonstrations (applied inputs,
    /// no dropout) after the fit.
    pub input_rmse: f64,
    /// Seconds spent.
    pub seconds: f64,
}

/// A controller mapping the measured state (and the time step) to the applied input.
///
/// Rollouts on the plant call [`Policy::act`]. Policies that are optimised by
/// gradient (MC-PILCO's RBF policy) also implement the batched forward pass over
/// particles, its reverse mode, and a flat parameter vector; the defaults make a
/// policy that is not differentiable say so.
///
/// Batched arrays are row-major: `x` is `M × nx`, `u` is `M × nu`.
///
/// # Example
///
/// A linear state feedback `u = kᵀx` for one input, differentiable, passing the
/// conformance kit (the tape keeps the batch's states for the reverse pass):
///
/// ```
/// use ebpilco_api::{Dropout, Error, Policy, Result, Tape};
/// use serde::{Deserialize, Serialize};
///
/// #[derive(Debug, Clone, Serialize, Deserialize)]
/// struct Linear {
///     gains: Vec<f64>,
/// }
///
/// #[ebpilco_api::plugin(summary = "a linear state feedback u = K x", example = "type = \"Linear\"\ngains = [-1.0, -2.0]\n")]
/// impl Policy for Linear {
///     fn act(&self, x: &[f64], _t: usize, u: &mut [f64]) -> Result<()> {
///         ebpilco_api::error::check_vector("Linear state", x, self.gains.len())?;
///         u[0] = self.gains.iter().zip(x).map(|(k, x)| k * x).sum();
///         Ok(())
///     }
///     fn parameters(&self) -> Vec<f64> {
///         self.gains.clone()
///     }
///     fn set_parameters(&mut self, theta: &[f64]) -> Result<()> {
///         ebpilco_api::error::check_vector("Linear parameters", theta, self.gains.len())?;
///         self.gains = theta.to_vec();
///         Ok(())
///     }
///     fn new_tape(&self, _particles: usize) -> Result<Tape> {
///         Ok(Box::new(Vec::<f64>::new()))
///     }
///     fn act_batch(
///         &self,
///         x: &[f64],
///         t: usize,
///         _dropout: Option<Dropout<'_>>,
///         tape: &mut Tape,
///         u: &mut [f64],
///     ) -> Result<()> {
///         let nx = self.gains.len();
///         for (row, out) in x.chunks(nx).zip(u.iter_mut()) {
///             self.act(row, t, std::slice::from_mut(out))?;
///         }
///         let kept = tape.downcast_mut::<Vec<f64>>();
///         let kept = kept.ok_or_else(|| Error::invalid("Linear", "foreign tape"))?;
///         kept.clear();
///         kept.extend_from_slice(x);
///         Ok(())
///     }
///     fn backward(
///         &self,
///         tape: &mut Tape,
///         d_u: &[f64],
///         d_x: &mut [f64],
///         d_theta: &mut [f64],
///     ) -> Result<()> {
///         let x = tape.downcast_ref::<Vec<f64>>();
///         let x = x.ok_or_else(|| Error::invalid("Linear", "foreign tape"))?;
///         let nx = self.gains.len();
///         for (p, &g) in d_u.iter().enumerate() {
///             for i in 0..nx {
///                 d_x[p * nx + i] += g * self.gains[i];
///                 d_theta[i] += g * x[p * nx + i];
///             }
///         }
///         Ok(())
///     }
///     fn clone_policy(&self) -> Box<dyn Policy> {
///         Box::new(self.clone())
///     }
/// }
///
/// let mut policy = Linear { gains: vec![-1.0, -0.5] };
/// let states = vec![vec![0.3, -0.1], vec![-1.2, 0.8]];
/// ebpilco_api::testing::check_policy(&mut policy, &states, 1, 0);
/// ```
#[typetag::serde(tag = "type")]
pub trait Policy: std::fmt::Debug + Send + Sync {
    /// Writes the input for measured state `x` at step `t` into `u`.
    fn act(&self, x: &[f64], t: usize, u: &mut [f64]) -> Result<()>;

    /// Whether the input depends on the time step `t` as well as on the state (a
    /// time-varying controller); false by default: a stationary policy, the same at
    /// every step, such as the RBF network.
    fn time_varying(&self) -> bool {
        false
    }

    /// Prepares a freshly configured policy for a system (sizes, initial parameters
    /// drawn from `rng`). Called once before the first use; a no-op by default.
    fn initialize(&mut self, _spec: &SystemSpec, _rng: &mut ChaCha8Rng) -> Result<()> {
        Ok(())
    }

    /// Draws fresh parameters after a failed optimisation (MC-PILCO re-initialises on
    /// NaN costs). By default the same as [`Self::initialize`].
    fn reinitialize(&mut self, spec: &SystemSpec, rng: &mut ChaCha8Rng) -> Result<()> {
        self.initialize(spec, rng)
    }

    /// The trainable parameters as one vector.
    fn parameters(&self) -> Vec<f64> {
        Vec::new()
    }

    /// Replaces the trainable parameters (same length as [`Self::parameters`]).
    fn set_parameters(&mut self, theta: &[f64]) -> Result<()> {
        if theta.is_empty() {
            Ok(())
        } else {
            Err(Error::invalid(
                "set_parameters",
                "this policy has no trainable parameters",
            ))
        }
    }

    /// The natural scale of each trainable parameter (order of [`Self::parameters`];
    /// `scales` comes filled with 1). Optimisers with scale-free steps (Adam moves every
    /// parameter by about its learning rate) may multiply each step by it, so a step is
    /// relative to the parameter's own size. Leaves every scale at 1 by default.
    fn parameter_scales(&self, _scales: &mut [f64]) {}

    /// A tape with buffers for batches of up to `particles` rows.
    fn new_tape(&self, _particles: usize) -> Result<Tape> {
        Err(Error::invalid("policy", "this policy is not differentiable"))
    }

    /// Batched actions at step `t` for the `M` rows of `x`, recorded on `tape` for
    /// [`Self::backward`]; `dropout` (if any) is applied to the hidden units.
    fn act_batch(
        &self,
        _x: &[f64],
        _t: usize,
        _dropout: Option<Dropout<'_>>,
        _tape: &mut Tape,
        _u: &mut [f64],
    ) -> Result<()> {
        Err(Error::invalid("policy", "this policy is not differentiable"))
    }

    /// Reverse mode through the last [`Self::act_batch`] on `tape`: given `∂L/∂u`,
    /// *adds* `∂L/∂x` (`M × nx`) and `∂L/∂θ` (length of [`Self::parameters`]).
    fn backward(&self, _tape: &mut Tape, _d_u: &[f64], _d_x: &mut [f64], _d_theta: &mut [f64]) -> Result<()> {
        Err(Error::invalid("policy", "this policy is not differentiable"))
    }

    /// Fits the policy to demonstrations (iLQR's inputs along its trajectories in
    /// EB-MC-PILCO). Policies that cannot be pretrained say so (the default).
    fn pretrain(
        &mut self,
        _data: &Demonstrations,
        _method: &PretrainMethod,
        _observer: &mut dyn Observer,
    ) -> Result<PretrainReport> {
        Err(Error::invalid(
            "policy",
            "this policy does not support pretraining",
        ))
    }

    /// A boxed copy.
    fn clone_policy(&self) -> Box<dyn Policy>;
}

impl Clone for Box<dyn Policy> {
    fn clone(&self) -> Self {
        self.clone_policy()
    }
}
