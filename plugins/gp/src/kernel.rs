//! The squared-exponential ARD kernel of the paper and the MC-PILCO reference:
//!
//! ```text
//! k(z, z') = λ² exp( −Σ_d (z_d − z'_d)² / ℓ_d² )
//! ```
//!
//! Note: **no factor ½** in the exponent (unlike GPyTorch's and scikit-learn's RBF);
//! a lengthscale here is √2 times theirs for the same function.

use serde::{Deserialize, Serialize};

/// SE-ARD hyperparameters of one GP, in natural units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeArd {
    /// `ℓ_d`, one per feature.
    pub lengthscales: Vec<f64>,
    /// `λ`: the prior standard deviation of the latent function.
    pub signal_std: f64,
    /// `σ_n`: the standard deviation of the observation noise.
    pub noise_std: f64,
}

impl SeArd {
    /// `k(a, b)`.
    pub fn eval(&self, a: &[f64], b: &[f64]) -> f64 {
        let d2: f64 = a
            .iter()
            .zip(b)
            .zip(&self.lengthscales)
            .map(|((x, y), l)| ((x - y) / l).powi(2))
            .sum();
        self.signal_std * self.signal_std * (-d2).exp()
    }

    /// Named values for reports, with feature names for the lengthscales.
    pub fn named(&self, feature_names: &[String]) -> Vec<(String, f64)> {
        let mut out: Vec<(String, f64)> = self
            .lengthscales
            .iter()
            .enumerate()
            .map(|(d, &l)| {
                let name = feature_names.get(d).cloned().unwrap_or_else(|| d.to_string());
                (format!("lengthscale[{name}]"), l)
            })
            .collect();
        out.push(("signal_std".into(), self.signal_std));
        out.push(("noise_std".into(), self.noise_std));
        out
    }
}
