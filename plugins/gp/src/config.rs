//! The config shared by the GP dynamics models.

use ebpilco_api::{Error, Result, SystemSpec};
use serde::{Deserialize, Serialize};

use crate::fit::FitMethod;
use crate::kernel::{Polynomial, Quadratic, SeArd};
use crate::sod::Sod;

/// Settings of a GP dynamics model, validated once with [`GpConfig::check`].
///
/// With `train = false` the given `lengthscales`, `signal_std` and `noise_std` (and,
/// with a polynomial part, `polynomial_linear`, `polynomial_offset`, `polynomial_a`,
/// `polynomial_b`) are used as they are (to compare against another GP library, say).
///
/// Every field added after the first experiment runs is skipped when serialising at
/// its default, so configs written before serialise byte for byte as they did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpConfig {
    /// Initial (or, with `train = false`, fixed) lengthscales, one per GP feature
    /// (non-angle states, sin and cos of angles, inputs). Default: 1 each, as the
    /// reference.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lengthscales: Option<Vec<f64>>,
    /// Initial (or fixed) signal std `λ`. Default: 1, as the reference; with
    /// `train_signal`, the std of the targets (where the fit of `λ` starts).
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
    /// Degree of the polynomial kernel part added to the SE kernel (see
    /// [`crate::kernel`]): 0 = none (the default), 1 = `k1`, 2 = `k1 + k2` (the
    /// reference's "SE + P(2)" of its main cart-pole test). Its scales are fitted
    /// jointly with the SE hyperparameters.
    ///
    /// On 60 cart-pole points the default L-BFGS, started from the reference's
    /// initial polynomial scales, often stops in poorer optima of the likelihood than
    /// the reference's own schedule (`optimizer = { method = "adam" }`, 1501 epochs,
    /// with `noise_std = 1.0`, the reference's initial noise), which is what
    /// `tests/gp_cartpole.rs` uses.
    #[serde(skip_serializing_if = "is_zero")]
    pub polynomial_degree: usize,
    /// Initial (or fixed) degree-1 scales `c_d`, one per GP feature. Default: 1 each,
    /// as the reference.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polynomial_linear: Option<Vec<f64>>,
    /// Initial (or fixed) degree-1 offset `c_0`. Default: 1, as the reference.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polynomial_offset: Option<f64>,
    /// Initial (or fixed) scales `a_d` of the first degree-2 factor, one per GP
    /// feature. Default: 2 each, the reference's initial kernel (see
    /// [`Polynomial`] for its factor-2 quirk).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polynomial_a: Option<Vec<f64>>,
    /// Initial (or fixed) scales `b_d` of the second degree-2 factor. Default: 1 each.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polynomial_b: Option<Vec<f64>>,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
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
            polynomial_degree: 0,
            polynomial_linear: None,
            polynomial_offset: None,
            polynomial_a: None,
            polynomial_b: None,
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
                ..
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
        self.check_polynomial()
    }

    fn check_polynomial(&self) -> Result<()> {
        let degree = self.polynomial_degree;
        if degree > 2 {
            return Err(Error::invalid(
                "polynomial_degree",
                format!("must be 0 (SE kernel only), 1 or 2, got {degree}"),
            ));
        }
        for (key, given, min_degree) in [
            ("polynomial_linear", self.polynomial_linear.is_some(), 1),
            ("polynomial_offset", self.polynomial_offset.is_some(), 1),
            ("polynomial_a", self.polynomial_a.is_some(), 2),
            ("polynomial_b", self.polynomial_b.is_some(), 2),
        ] {
            if given && degree < min_degree {
                return Err(Error::invalid(
                    key,
                    format!(
                        "is only used with polynomial_degree >= {min_degree}, but polynomial_degree = {degree}"
                    ),
                ));
            }
            if !given && degree >= min_degree && !self.train {
                return Err(Error::invalid(
                    "train",
                    format!("train = false with polynomial_degree = {degree} needs {key}"),
                ));
            }
        }
        for (key, values) in [
            ("polynomial_linear", &self.polynomial_linear),
            ("polynomial_a", &self.polynomial_a),
            ("polynomial_b", &self.polynomial_b),
        ] {
            for (i, &v) in values.iter().flatten().enumerate() {
                positive(&format!("{key}[{i}]"), v)?;
            }
        }
        if let Some(c) = self.polynomial_offset {
            positive("polynomial_offset", c)?;
        }
        Ok(())
    }

    /// [`Self::check`], and that the per-feature lists (`lengthscales`,
    /// `polynomial_linear`, …) have one entry per GP feature of `spec`.
    pub fn check_for(&self, spec: &SystemSpec) -> Result<()> {
        self.check()?;
        self.initial(crate::features::FeatureMap::new(spec).dim(), &[])
            .map(|_| ())
    }

    /// The starting hyperparameters for `dim` features and targets `y`.
    pub fn initial(&self, dim: usize, y: &[f64]) -> Result<SeArd> {
        let lengthscales = per_feature("lengthscales", &self.lengthscales, dim, 1.0)?;
        let polynomial = match Polynomial::reference_initial(dim, self.polynomial_degree) {
            None => None,
            Some(init) => Some(Polynomial {
                linear: per_feature("polynomial_linear", &self.polynomial_linear, dim, 1.0)?,
                offset: self.polynomial_offset.unwrap_or(init.offset),
                quadratic: match init.quadratic {
                    None => None,
                    Some(_) => Some(Quadratic {
                        a: per_feature("polynomial_a", &self.polynomial_a, dim, 2.0)?,
                        b: per_feature("polynomial_b", &self.polynomial_b, dim, 1.0)?,
                    }),
                },
            }),
        };
        let std = mean_and_variance(y).1.sqrt();
        let scale = if std.is_finite() && std > 1e-8 { std } else { 1.0 };
        Ok(SeArd {
            lengthscales,
            // A fitted λ starts at the targets' scale: from λ = 1 on targets with a std
            // of 10 or more, L-BFGS can settle in the optimum that calls all of it noise.
            signal_std: self.signal_std.unwrap_or(if self.train && self.train_signal {
                scale
            } else {
                1.0
            }),
            noise_std: self
                .noise_std
                .unwrap_or((0.1 * scale).max(self.min_noise_std * 1.01)),
            polynomial,
        })
    }

    /// Whether `h` (a previous fit, for a warm start) has the kernel structure this
    /// config asks for on `dim` features.
    pub fn matches(&self, h: &SeArd, dim: usize) -> bool {
        h.lengthscales.len() == dim
            && h.polynomial_degree() == self.polynomial_degree
            && h.polynomial.as_ref().is_none_or(|p| p.has_dim(dim))
    }
}

/// The values of the per-feature setting `key`, or `default` for each of `dim`
/// features; an error naming `key` if the count is wrong.
fn per_feature(key: &str, given: &Option<Vec<f64>>, dim: usize, default: f64) -> Result<Vec<f64>> {
    match given {
        Some(v) if v.len() != dim => Err(Error::invalid(
            key,
            format!(
                "the model has {dim} GP features, {} {} given",
                v.len(),
                if key == "lengthscales" {
                    "lengthscales were"
                } else {
                    "values were"
                }
            ),
        )),
        Some(v) => Ok(v.clone()),
        None => Ok(vec![default; dim]),
    }
}

/// The mean and (population) variance of `y`; `(NaN, NaN)` when empty.
pub(crate) fn mean_and_variance(y: &[f64]) -> (f64, f64) {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    (mean, y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n)
}
