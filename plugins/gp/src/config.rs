//! The config shared by the GP dynamics models.

use ebpilco_api::{Error, Result};
use serde::{Deserialize, Serialize};

use crate::fit::FitMethod;
use crate::kernel::SeArd;
use crate::sod::Sod;

/// Settings of a GP dynamics model, validated once with [`GpConfig::check`].
///
/// With `train = false` the given `lengthscales`, `signal_std` and `noise_std` are used
/// as they are (to compare against another GP library, say).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpConfig {
    /// Initial (or, with `train = false`, fixed) lengthscales, one per GP feature
    /// (non-angle states, sin and cos of angles, inputs). Default: 1 each, as the
    /// reference.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lengthscales: Option<Vec<f64>>,
    /// Initial (or fixed) signal std `λ`. Default: 1, as the reference.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub signal_std: Option<f64>,
    /// Initial (or fixed) noise std `σ_n`. Default: a tenth of the std of the targets.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_std: Option<f64>,
    /// Optimise the hyperparameters by maximum marginal likelihood.
    pub train: bool,
    /// Optimise `λ` too. Off by default, as in the reference, which keeps `λ = 1`:
    /// a trained `λ` grows to fit near-linear trends (seen: λ = 8.5 with lengthscales
    /// of 1e6 on cart-pole-like data), which makes `Γ` ill-conditioned (κ ∝ λ²/σ_n²)
    /// and costs the explicit-inverse variance its precision.
    pub train_signal: bool,
    /// Lower bound on `σ_n`, so a fit cannot shrink the noise to a singular Gram matrix.
    pub min_noise_std: f64,
    /// Start each fit from the previous fit's hyperparameters instead of re-initialising
    /// (the reference re-initialises every trial).
    pub warm_start: bool,
    /// The optimiser.
    pub optimizer: FitMethod,
    /// Subset of data after fitting; absent = use every point.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sod: Option<Sod>,
}

impl Default for GpConfig {
    fn default() -> Self {
        GpConfig {
            lengthscales: None,
            signal_std: None,
            noise_std: None,
            train: true,
            train_signal: false,
            min_noise_std: 1e-4,
            warm_start: false,
            optimizer: FitMethod::default(),
            sod: None,
        }
    }
}

fn positive(key: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(key, format!("must be a positive number, got {v}")))
    }
}

impl GpConfig {
    /// Checks every field whose validity does not depend on the data.
    pub fn check(&self) -> Result<()> {
        for (i, &l) in self.lengthscales.iter().flatten().enumerate() {
            positive(&format!("lengthscales[{i}]"), l)?;
        }
        if let Some(s) = self.signal_std {
            positive("signal_std", s)?;
        }
        if let Some(s) = self.noise_std {
            positive("noise_std", s)?;
            if s < self.min_noise_std {
                return Err(Error::invalid(
                    "noise_std",
                    format!("{s} is below min_noise_std = {}", self.min_noise_std),
                ));
            }
        }
        positive("min_noise_std", self.min_noise_std)?;
        if !self.train
            && (self.lengthscales.is_none() || self.signal_std.is_none() || self.noise_std.is_none())
        {
            return Err(Error::invalid(
                "train",
                "train = false needs lengthscales, signal_std and noise_std",
            ));
        }
        match self.optimizer {
            FitMethod::Lbfgs {
                max_iterations,
                value_tolerance,
            } => {
                if max_iterations == 0 {
                    return Err(Error::invalid("optimizer.max_iterations", "must be at least 1"));
                }
                positive("optimizer.value_tolerance", value_tolerance)?;
            }
            FitMethod::Adam { lr, epochs } => {
                positive("optimizer.lr", lr)?;
                if epochs == 0 {
                    return Err(Error::invalid("optimizer.epochs", "must be at least 1"));
                }
            }
        }
        if let Some(sod) = &self.sod {
            positive("sod.threshold", sod.threshold)?;
        }
        Ok(())
    }

    /// The starting hyperparameters for `dim` features and targets `y`.
    pub fn initial(&self, dim: usize, y: &[f64]) -> Result<SeArd> {
        let lengthscales = match &self.lengthscales {
            Some(l) if l.len() != dim => {
                return Err(Error::invalid(
                    "lengthscales",
                    format!(
                        "the model has {dim} GP features, {} lengthscales were given",
                        l.len()
                    ),
                ));
            }
            Some(l) => l.clone(),
            None => vec![1.0; dim],
        };
        let n = y.len().max(1) as f64;
        let mean = y.iter().sum::<f64>() / n;
        let std = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        let scale = if std.is_finite() && std > 1e-8 { std } else { 1.0 };
        Ok(SeArd {
            lengthscales,
            signal_std: self.signal_std.unwrap_or(1.0),
            noise_std: self
                .noise_std
                .unwrap_or((0.1 * scale).max(self.min_noise_std * 1.01)),
        })
    }
}
