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
    /// Variance of the initial state's entries (the reference: 1e-4 each).
    pub x0_var: InitialVariance,
}

/// The variance of the initial state's entries around their mean, independent per
/// entry: one value for every entry (`x0_var = 1e-4`) or one per state in the plant's
/// state order (`x0_var = [0.01, 0.01, 1e-4, 0.01]`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum InitialVariance {
    /// The same variance for every entry.
    Same(f64),
    /// One variance per state entry.
    PerState(Vec<f64>),
}

impl<'de> Deserialize<'de> for InitialVariance {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = InitialVariance;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a variance (a number) or one variance per state (an array of numbers)")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> std::result::Result<Self::Value, E> {
                Ok(InitialVariance::Same(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> std::result::Result<Self::Value, E> {
                Ok(InitialVariance::Same(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> std::result::Result<Self::Value, E> {
                Ok(InitialVariance::Same(v as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> std::result::Result<Self::Value, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = seq.next_element::<f64>()? {
                    v.push(x);
                }
                Ok(InitialVariance::PerState(v))
            }
        }
        d.deserialize_any(Visit)
    }
}

impl From<f64> for InitialVariance {
    fn from(var: f64) -> Self {
        InitialVariance::Same(var)
    }
}

impl std::fmt::Display for InitialVariance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InitialVariance::Same(v) => write!(f, "{v}"),
            InitialVariance::PerState(v) => write!(f, "{v:?}"),
        }
    }
}

impl InitialVariance {
    /// The standard deviation of each of `nx` entries; a variance that is negative or
    /// not finite, or a count other than `nx`, is an error naming `rollout.x0_var`.
    ///
    /// ```
    /// use ebpilco_api::rollout::InitialVariance;
    /// assert_eq!(InitialVariance::Same(0.04).stds(2).unwrap(), [0.2, 0.2]);
    /// assert_eq!(InitialVariance::PerState(vec![0.01, 0.0]).stds(2).unwrap(), [0.1, 0.0]);
    /// assert!(InitialVariance::PerState(vec![0.01]).stds(2).is_err());
    /// assert!(InitialVariance::Same(-1.0).stds(2).is_err());
    /// ```
    pub fn stds(&self, nx: usize) -> Result<Vec<f64>> {
        self.stds_of("rollout.x0_var", nx)
    }

    /// [`InitialVariance::stds`] for a variance read from the config key `key`, which
    /// an error names.
    pub fn stds_of(&self, key: &str, nx: usize) -> Result<Vec<f64>> {
        let vars = match self {
            InitialVariance::Same(v) => vec![*v; nx],
            InitialVariance::PerState(v) => {
                crate::error::check_vector(key, v, nx)?;
                v.clone()
            }
        };
        if let Some(v) = vars.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
            return Err(Error::invalid(
                key,
                format!("a variance must be a finite number ≥ 0, got {v}"),
            ));
        }
        Ok(vars.iter().map(|v| v.sqrt()).collect())
    }
}

impl Default for RolloutSettings {
    fn default() -> Self {
        RolloutSettings {
            horizon: 3.0,
            noise_std: 0.01,
            x0_mean: None,
            x0_var: InitialVariance::Same(1e-4),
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
        self.x0_var.stds(nx)?;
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

/// Draws `x0 ~ N(mean, diag(var))`; an invalid `var` (see [`InitialVariance::stds`])
/// is an error.
///
/// ```
/// use ebpilco_api::rollout::{InitialVariance, sample_x0};
/// use rand::SeedableRng;
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
/// let x0 = sample_x0(&[0.0, 1.0], &InitialVariance::Same(1e-4), &mut rng).unwrap();
/// assert!((x0[1] - 1.0).abs() < 0.1);
/// let fixed = sample_x0(&[0.0, 1.0], &InitialVariance::PerState(vec![1e-4, 0.0]), &mut rng).unwrap();
/// assert_eq!(fixed[1], 1.0);
/// assert!(sample_x0(&[0.0], &InitialVariance::Same(-1.0), &mut rng).is_err());
/// ```
pub fn sample_x0(mean: &[f64], var: &InitialVariance, rng: &mut impl Rng) -> Result<Vec<f64>> {
    sample_x0_per_state(mean, &var.stds(mean.len())?, rng)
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
