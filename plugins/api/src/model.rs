//! The [`DynamicsModel`] trait: learned (or known) one-step dynamics.

use std::any::Any;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::observer::Observer;
use crate::spec::SystemSpec;

/// Transitions `(x_t, u_t) → x_{t+1}` observed so far, one row each.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transitions {
    /// `x_t` per row.
    pub states: Vec<Vec<f64>>,
    /// `u_t` per row.
    pub inputs: Vec<Vec<f64>>,
    /// `x_{t+1}` per row.
    pub next_states: Vec<Vec<f64>>,
}

impl Transitions {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Appends the transitions of a trajectory: `states` has one row more than
    /// `inputs` (the final state only serves as a target).
    pub fn push_trajectory(&mut self, states: &[Vec<f64>], inputs: &[Vec<f64>]) {
        for (t, u) in inputs.iter().enumerate().take(states.len().saturating_sub(1)) {
            self.states.push(states[t].clone());
            self.inputs.push(u.clone());
            self.next_states.push(states[t + 1].clone());
        }
    }

    /// Checks that every row has the dimensions of `spec` and is finite.
    pub fn check(&self, spec: &SystemSpec) -> Result<()> {
        if self.inputs.len() != self.len() || self.next_states.len() != self.len() {
            return Err(Error::invalid(
                "transitions",
                format!(
                    "{} states, {} inputs and {} next states: the counts must agree",
                    self.len(),
                    self.inputs.len(),
                    self.next_states.len()
                ),
            ));
        }
        for i in 0..self.len() {
            crate::error::check_vector(
                &format!("state of transition {i}"),
                &self.states[i],
                spec.state_dim(),
            )?;
            crate::error::check_vector(
                &format!("input of transition {i}"),
                &self.inputs[i],
                spec.input_dim(),
            )?;
            crate::error::check_vector(
                &format!("next state of transition {i}"),
                &self.next_states[i],
                spec.state_dim(),
            )?;
        }
        Ok(())
    }
}

/// The mean one-step map and its Jacobians at one point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Linearization {
    /// Mean next state.
    pub mean: Vec<f64>,
    /// Latent variance of each next-state entry.
    pub var: Vec<f64>,
    /// `∂mean/∂x`, `nx × nx`, row-major.
    pub f_x: Vec<f64>,
    /// `∂mean/∂u`, `nx × nu`, row-major.
    pub f_u: Vec<f64>,
}

/// What one fitted output (one GP) learned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputFit {
    /// What it predicts, e.g. `"delta p_dot"`.
    pub name: String,
    /// Named hyperparameters after fitting (`lengthscale[0]`, `signal_std`, ...).
    pub hyperparameters: Vec<(String, f64)>,
    /// Log marginal likelihood of the training targets (with the `N/2 log 2π` term).
    pub log_marginal_likelihood: f64,
    /// Optimiser iterations.
    pub iterations: usize,
    /// Wall-clock seconds of this output's fit.
    pub seconds: f64,
    /// Training points offered.
    pub points: usize,
    /// Training points kept (fewer with subset of data).
    pub points_kept: usize,
}

/// What a [`DynamicsModel::fit`] did, per output.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// One entry per fitted output; empty for models with nothing to learn.
    pub outputs: Vec<OutputFit>,
}

/// Scratch space of one batched prediction: buffers sized for a number of particles,
/// and whatever the backward pass needs. Created by [`DynamicsModel::new_tape`],
/// reused across steps and optimisation iterations (so the hot loop allocates nothing).
pub type Tape = Box<dyn Any + Send + Sync>;

/// One-step dynamics `x_{t+1} ~ N(mean(x_t, u_t), diag(var(x_t, u_t)))`.
///
/// GP models learn it from data; an analytic plant can be a model too (zero
/// variance), which turns "iLQR on the true model" into a config.
///
/// Batched arrays are row-major: `x` is `M × nx`, `u` is `M × nu`, `mean`/`var` are
/// `M × nx`, for `M` particles.
///
/// # Contract (checked by [`crate::testing::check_dynamics_model`])
/// - `linearize` is the exact derivative of `predict`'s mean;
/// - `backward` is the exact vector-Jacobian product of `predict`'s `(mean, var)`;
/// - a batch gives the same rows as single predictions;
/// - a serde round trip of a fitted model predicts the same.
///
/// # Example
///
/// The exact model of a point mass on a rail (`p' = p + ṗ dt + ½ (u/m) dt²`,
/// `ṗ' = ṗ + (u/m) dt`, no variance): it learns nothing from data, and passes the kit.
///
/// ```
/// use ebpilco_api::model::{batch_rows, not_fitted};
/// use ebpilco_api::spec::{Bounds, SystemSpec};
/// use ebpilco_api::{DynamicsModel, FitReport, Observer, Result, Tape, Transitions};
/// use serde::{Deserialize, Serialize};
///
/// #[derive(Debug, Clone, Serialize, Deserialize)]
/// struct PointMassModel {
///     mass: f64,
///     spec: Option<SystemSpec>,
/// }
///
/// #[ebpilco_api::plugin(summary = "the exact model of a point mass", example = "type = \"PointMassModel\"\nmass = 1.0\n")]
/// impl DynamicsModel for PointMassModel {
///     fn fit(
///         &mut self,
///         spec: &SystemSpec,
///         _data: &Transitions,
///         _observer: &mut dyn Observer,
///     ) -> Result<FitReport> {
///         self.spec = Some(spec.clone());
///         Ok(FitReport::default())
///     }
///     fn spec(&self) -> Option<&SystemSpec> {
///         self.spec.as_ref()
///     }
///     fn learns_from_data(&self) -> bool {
///         false
///     }
///     fn new_tape(&self, _particles: usize) -> Result<Tape> {
///         Ok(Box::new(()))
///     }
///     fn predict(
///         &self,
///         x: &[f64],
///         u: &[f64],
///         _tape: &mut Tape,
///         mean: &mut [f64],
///         var: &mut [f64],
///     ) -> Result<()> {
///         let spec = self.spec.as_ref().ok_or_else(|| not_fitted("PointMassModel"))?;
///         let m = batch_rows(spec, x, u, &[mean, var])?;
///         let dt = spec.dt;
///         for p in 0..m {
///             let a = u[p] / self.mass;
///             mean[2 * p] = x[2 * p] + x[2 * p + 1] * dt + 0.5 * a * dt * dt;
///             mean[2 * p + 1] = x[2 * p + 1] + a * dt;
///         }
///         var.fill(0.0);
///         Ok(())
///     }
///     fn backward(
///         &self,
///         _tape: &mut Tape,
///         d_mean: &[f64],
///         _d_var: &[f64],
///         d_x: &mut [f64],
///         d_u: &mut [f64],
///     ) -> Result<()> {
///         let dt = self.spec.as_ref().ok_or_else(|| not_fitted("PointMassModel"))?.dt;
///         for p in 0..d_u.len() {
///             let (gp, gv) = (d_mean[2 * p], d_mean[2 * p + 1]);
///             d_x[2 * p] = gp;
///             d_x[2 * p + 1] = gp * dt + gv;
///             d_u[p] = (gp * 0.5 * dt * dt + gv * dt) / self.mass;
///         }
///         Ok(())
///     }
///     fn clone_model(&self) -> Box<dyn DynamicsModel> {
///         Box::new(self.clone())
///     }
/// }
///
/// let spec = SystemSpec {
///     state_names: vec!["p".into(), "p_dot".into()],
///     input_names: vec!["force".into()],
///     dt: 0.05,
///     input_bounds: vec![Bounds::symmetric(1.0)],
///     angles: vec![],
///     position_velocity: vec![],
///     chain: None,
/// };
/// let mut model = PointMassModel { mass: 2.0, spec: None };
/// let mut quiet = ebpilco_api::observer::Silent;
/// model.fit(&spec, &Transitions::default(), &mut quiet).unwrap();
/// let points = vec![(vec![0.3, -1.0], vec![0.5]), (vec![2.0, 0.1], vec![-0.2])];
/// ebpilco_api::testing::check_dynamics_model(&model, &points);
/// ```
#[typetag::serde(tag = "type")]
pub trait DynamicsModel: std::fmt::Debug + Send + Sync {
    /// Learns from all transitions so far (re-initialising or warm-starting as the
    /// model's config says). `spec` is the plant's.
    fn fit(
        &mut self,
        spec: &SystemSpec,
        data: &Transitions,
        observer: &mut dyn Observer,
    ) -> Result<FitReport>;

    /// The spec the model was fitted for; `None` before the first fit.
    fn spec(&self) -> Option<&SystemSpec>;

    /// Per state entry, the variance of the observation noise the model was fitted
    /// with (for a GP, `σ_n²` of the output behind the entry, scaled as the entry
    /// depends on it). Added to [`DynamicsModel::predict`]'s latent variance, it gives a
    /// draw from the predictive distribution of a *measured* next state. Zeros by
    /// default (an exact model), and an error before the first fit.
    fn noise_variance(&self) -> Result<Vec<f64>> {
        match self.spec() {
            Some(spec) => Ok(vec![0.0; spec.state_dim()]),
            None => Err(not_fitted("noise_variance")),
        }
    }

    /// Whether the model is learned from transitions (a GP) rather than known (an
    /// exact model of the plant, which `fit` leaves as it is): a stage that fits a
    /// learned model needs a trial before it. True by default.
    fn learns_from_data(&self) -> bool {
        true
    }

    /// Checks the model's settings against the plant's `spec` before any data is
    /// seen (one lengthscale per feature, say), so that a config is refused on load
    /// rather than at the first fit. Errors name the key. Default: nothing to check.
    fn check(&self, _spec: &SystemSpec) -> Result<()> {
        Ok(())
    }

    /// For each state entry, which independent standard-normal draw drives its
    /// sample. Entries that share a source are perfectly correlated: the
    /// speed-integration model integrates one sampled velocity change into both the
    /// velocity and its position, so both share one source. Default: all independent.
    fn noise_sources(&self) -> Vec<usize> {
        (0..self.spec().map_or(0, |s| s.state_dim())).collect()
    }

    /// A tape with buffers for up to `particles` rows.
    fn new_tape(&self, particles: usize) -> Result<Tape>;

    /// Batched prediction: writes `mean` and latent `var` (`M × nx`) for the `M` rows of
    /// `x` and `u`, and records what [`Self::backward`] needs on `tape`.
    fn predict(&self, x: &[f64], u: &[f64], tape: &mut Tape, mean: &mut [f64], var: &mut [f64])
    -> Result<()>;

    /// Reverse mode through the last [`Self::predict`] recorded on `tape`: given
    /// `∂L/∂mean` and `∂L/∂var` (`M × nx`), writes (not accumulates) `∂L/∂x` (`M × nx`)
    /// and `∂L/∂u` (`M × nu`).
    /// The tape is mutable only for scratch space; the recorded prediction is kept.
    fn backward(
        &self,
        tape: &mut Tape,
        d_mean: &[f64],
        d_var: &[f64],
        d_x: &mut [f64],
        d_u: &mut [f64],
    ) -> Result<()>;

    /// The mean map, its variance and its Jacobians at one point (what iLQR needs).
    ///
    /// The default runs one prediction and one backward pass per state entry (the
    /// Jacobian's rows are vector-Jacobian products with unit vectors), so it is
    /// exact and consistent with [`Self::backward`] by construction.
    fn linearize(&self, x: &[f64], u: &[f64]) -> Result<Linearization> {
        let spec = self.spec().ok_or_else(|| not_fitted("linearize"))?;
        let (nx, nu) = (spec.state_dim(), spec.input_dim());
        crate::error::check_vector("state of linearize", x, nx)?;
        crate::error::check_vector("input of linearize", u, nu)?;
        let mut tape = self.new_tape(1)?;
        let (mut mean, mut var) = (vec![0.0; nx], vec![0.0; nx]);
        self.predict(x, u, &mut tape, &mut mean, &mut var)?;
        let (mut f_x, mut f_u) = (vec![0.0; nx * nx], vec![0.0; nx * nu]);
        let (mut unit, zero) = (vec![0.0; nx], vec![0.0; nx]);
        for r in 0..nx {
            unit.iter_mut()
                .enumerate()
                .for_each(|(i, v)| *v = f64::from(u8::from(i == r)));
            self.backward(
                &mut tape,
                &unit,
                &zero,
                &mut f_x[r * nx..(r + 1) * nx],
                &mut f_u[r * nu..(r + 1) * nu],
            )?;
        }
        Ok(Linearization { mean, var, f_x, f_u })
    }

    /// A boxed copy.
    fn clone_model(&self) -> Box<dyn DynamicsModel>;
}

impl Clone for Box<dyn DynamicsModel> {
    fn clone(&self) -> Self {
        self.clone_model()
    }
}

/// Predicts one row (allocates a tape: for occasional use, not in loops).
pub fn predict_one(model: &dyn DynamicsModel, x: &[f64], u: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    let mut tape = model.new_tape(1)?;
    let (mut mean, mut var) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    model.predict(x, u, &mut tape, &mut mean, &mut var)?;
    Ok((mean, var))
}

/// The error for a model used before [`DynamicsModel::fit`].
pub fn not_fitted(model: &str) -> Error {
    Error::invalid(model, "the model has not been fitted yet")
}

/// Checks the shapes of a batched call against `spec` and returns the number of rows.
pub fn batch_rows(spec: &SystemSpec, x: &[f64], u: &[f64], out: &[&[f64]]) -> Result<usize> {
    let nx = spec.state_dim();
    let m = x.len() / nx;
    if x.len() != m * nx || m == 0 {
        return Err(Error::invalid(
            "batched states",
            format!("length {} is not a positive multiple of {nx}", x.len()),
        ));
    }
    if u.len() != m * spec.input_dim() {
        return Err(Error::Dimension {
            what: "batched inputs".into(),
            expected: m * spec.input_dim(),
            got: u.len(),
        });
    }
    for o in out {
        if o.len() != m * nx {
            return Err(Error::Dimension {
                what: "batched outputs".into(),
                expected: m * nx,
                got: o.len(),
            });
        }
    }
    Ok(m)
}
