//! Closed-loop rollouts on a plant with measurement noise, shared by every stage.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::plant::Plant;

/// What happened on the plant during one trial.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Rollout {
    /// True states `x_0 … x_T` (`T + 1` rows).
    pub true_states: Vec<Vec<f64>>,
    /// Measured states: true states plus measurement noise (what the learner sees).
    pub measured: Vec<Vec<f64>>,
    /// Applied inputs `u_0 … u_{T−1}`.
    pub inputs: Vec<Vec<f64>>,
}

impl Rollout {
    /// The trial's cost: `cost` summed over the true states, each with the input
    /// applied at it (zero input at the final state, which has none).
    pub fn cost_sum(&self, cost: &dyn crate::Cost) -> f64 {
        let zero = vec![0.0; self.inputs.first().map_or(0, Vec::len)];
        self.true_states
            .iter()
            .enumerate()
            .map(|(t, x)| cost.value(x, self.inputs.get(t).map_or(&zero[..], |u| u)))
            .sum()
    }
}

/// How rollouts on the plant are run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RolloutSettings {
    /// Length of a trial in seconds (a multiple of the plant's `dt`).
    pub horizon: f64,
    /// Std of the Gaussian noise added to every measured state entry.
    pub noise_std: f64,
    /// Mean of the initial state (default: the plant's rest state).
    pub x0_mean: Option<Vec<f64>>,
    /// Variance of each initial-state entry (the reference: 1e-4).
    pub x0_var: f64,
}

impl Default for RolloutSettings {
    fn default() -> Self {
        RolloutSettings {
            horizon: 3.0,
            noise_std: 0.01,
            x0_mean: None,
            x0_var: 1e-4,
        }
    }
}

impl RolloutSettings {
    /// Checks the settings against a plant's sample time and state dimension, and
    /// returns the number of control steps.
    pub fn check(&self, dt: f64, nx: usize) -> Result<usize> {
        let steps = (self.horizon / dt).round();
        if !(self.horizon.is_finite() && self.horizon > 0.0)
            || (steps * dt - self.horizon).abs() > 1e-9 * self.horizon.max(1.0)
        {
            return Err(Error::invalid(
                "rollout.horizon",
                format!(
                    "must be a positive multiple of the plant's dt = {dt} s, got {}",
                    self.horizon
                ),
            ));
        }
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(Error::invalid(
                "rollout.noise_std",
                format!("must be a non-negative number, got {}", self.noise_std),
            ));
        }
        if !(self.x0_var.is_finite() && self.x0_var >= 0.0) {
            return Err(Error::invalid(
                "rollout.x0_var",
                format!("must be a non-negative number, got {}", self.x0_var),
            ));
        }
        if let Some(m) = &self.x0_mean {
            crate::error::check_vector("rollout.x0_mean", m, nx)?;
        }
        // A trial keeps its true and measured states and its inputs, in a few copies.
        crate::memory::check_fits(
            "rollout.horizon",
            &format!("a trial of {steps} steps"),
            steps * (2 * nx + 1) as f64 * 8.0 * 4.0,
            crate::memory::total_bytes(),
            "shorten the horizon",
        )?;
        Ok(steps as usize)
    }

    /// The initial-state mean for a plant whose rest state is `rest`.
    pub fn mean(&self, rest: &[f64]) -> Vec<f64> {
        self.x0_mean.clone().unwrap_or_else(|| rest.to_vec())
    }
}

/// Draws `x0 ~ N(mean, var·I)`; a negative or non-finite `var` is an error.
///
/// ```
/// use rand::SeedableRng;
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
/// let x0 = ebpilco_api::rollout::sample_x0(&[0.0, 1.0], 1e-4, &mut rng).unwrap();
/// assert!((x0[1] - 1.0).abs() < 0.1);
/// assert!(ebpilco_api::rollout::sample_x0(&[0.0], -1.0, &mut rng).is_err());
/// ```
pub fn sample_x0(mean: &[f64], var: f64, rng: &mut impl Rng) -> Result<Vec<f64>> {
    if !(var.is_finite() && var >= 0.0) {
        return Err(Error::invalid(
            "rollout.x0_var",
            format!("must be a finite number ≥ 0, got {var}"),
        ));
    }
    sample_x0_per_state(mean, &vec![var.sqrt(); mean.len()], rng)
}

/// Draws `x0_i ~ N(mean_i, std_i²)`, one draw per state in order (so equal stds
/// `√var` give [`sample_x0`]'s draws); a std that is negative or not finite, or a
/// count other than the mean's, is an error.
pub fn sample_x0_per_state(mean: &[f64], std: &[f64], rng: &mut impl Rng) -> Result<Vec<f64>> {
    if std.len() != mean.len() {
        return Err(Error::invalid(
            "initial-state std",
            format!("{} entries for {} states", std.len(), mean.len()),
        ));
    }
    mean.iter()
        .zip(std)
        .map(|(&m, &s)| {
            let normal =
                Normal::new(0.0, s).map_err(|e| Error::invalid("initial-state std", format!("{s}: {e}")))?;
            Ok(m + normal.sample(rng))
        })
        .collect()
}

/// Runs `steps` control steps on `plant` from `x0`: at each step the controller sees
/// the measured state (true state plus `N(0, noise_std²)` per entry) and the step
/// index, and returns the input to apply.
pub fn closed_loop<R: Rng>(
    plant: &mut dyn Plant,
    x0: &[f64],
    steps: usize,
    noise_std: f64,
    rng: &mut R,
    mut controller: impl FnMut(&[f64], usize, &mut R) -> Result<Vec<f64>>,
) -> Result<Rollout> {
    let normal = Normal::new(0.0, noise_std).map_err(|e| Error::invalid("noise_std", e.to_string()))?;
    let measure = |x: &[f64], rng: &mut R| -> Vec<f64> { x.iter().map(|v| v + normal.sample(rng)).collect() };
    plant.reset(x0)?;
    let dt = plant.spec().dt;
    let mut out = Rollout::default();
    let mut x = crate::plant::finite_state(plant.state(), 0, dt)?;
    for t in 0..steps {
        let y = measure(&x, rng);
        let u = controller(&y, t, rng)?;
        out.true_states.push(x);
        out.measured.push(y);
        x = crate::plant::finite_state(plant.step(&u)?, t + 1, dt)?;
        out.inputs.push(u);
    }
    out.measured.push(measure(&x, rng));
    out.true_states.push(x);
    Ok(out)
}
