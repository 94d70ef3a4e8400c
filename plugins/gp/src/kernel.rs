//! The kernel of one GP: the squared-exponential ARD kernel of the paper and the
//! MC-PILCO reference, optionally plus the reference's polynomial part "P(d)".
//!
//! ```text
//! k(z, z') = k_SE(z, z') + k_P(z, z')
//! k_SE(z, z') = λ² exp( −Σ_d (z_d − z'_d)² / ℓ_d² )
//! ```
//!
//! Note: **no factor ½** in the exponent (unlike GPyTorch's and scikit-learn's RBF);
//! a lengthscale here is √2 times theirs for the same function.
//!
//! The polynomial part ([`Polynomial`], absent by default) works on the same features
//! `z` as the SE part (non-angle states raw, sin and cos of angles, inputs):
//!
//! ```text
//! degree 1:  k_P = k1 = Σ_d c_d² z_d z'_d + c_0²
//! degree 2:  k_P = k1 + k2,   k2 = (Σ_d a_d² z_d z'_d) · (Σ_d b_d² z_d z'_d)
//! ```
//!
//! It lets a GP extrapolate products such as `u·cos θ` or `sin θ·cos θ` that the
//! cart-pole's accelerations contain and that a stationary SE kernel on a few dozen
//! points cannot. The observation noise `σ_n²` is added once, on the training
//! diagonal of the sum.

use serde::{Deserialize, Serialize};

/// Hyperparameters of one GP, in natural units: the SE-ARD part, the noise and,
/// optionally, the polynomial part (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeArd {
    /// `ℓ_d`, one per feature.
    pub lengthscales: Vec<f64>,
    /// `λ`: the prior standard deviation of the SE part of the latent function.
    pub signal_std: f64,
    /// `σ_n`: the standard deviation of the observation noise.
    pub noise_std: f64,
    /// The polynomial part added to the SE kernel; absent = SE only (and absent from
    /// the JSON, so fitted models from before it existed load unchanged).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polynomial: Option<Polynomial>,
}

/// The polynomial kernel part `k1 (+ k2)` of the MC-PILCO reference
/// (`get_Volterra_MPK_GP`), all scales positive (fitted as their logarithms).
///
/// **(quirk)** The reference's degree-2 part multiplies the first factor's diagonal
/// by 2, so its `k2` is `(Σ_d 4 e^{2θ_d} z_d z'_d)(Σ_d e^{2θ'_d} z_d z'_d)` with
/// log-parameters `θ, θ'` initialised to 0, i.e. `4 (z·z')²` at initialisation. Here
/// `k2` has no hidden factor; instead [`Polynomial::reference_initial`] starts from
/// `a_d = 2`, `b_d = 1`, which is the same kernel. Since `log a_d = θ_d + ln 2`
/// is only a shift of the log-parameter, a fit (whose gradients are with respect to
/// the log-scales) follows exactly the reference's trajectory; only the meaning of a
/// fixed `a_d` differs by that factor 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Polynomial {
    /// `c_d`, one per feature: the degree-1 scales.
    pub linear: Vec<f64>,
    /// `c_0`: the degree-1 offset (`k1` contains `c_0²`).
    pub offset: f64,
    /// The degree-2 part; absent for degree 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quadratic: Option<Quadratic>,
}

/// The degree-2 part `k2 = (Σ_d a_d² z_d z'_d)(Σ_d b_d² z_d z'_d)` of a [`Polynomial`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quadratic {
    /// `a_d`, one per feature: the scales of the first factor.
    pub a: Vec<f64>,
    /// `b_d`, one per feature: the scales of the second factor.
    pub b: Vec<f64>,
}

/// `Σ_d s_d² x_d y_d`.
fn scaled_dot(s: &[f64], x: &[f64], y: &[f64]) -> f64 {
    s.iter().zip(x).zip(y).map(|((s, x), y)| s * s * x * y).sum()
}

impl Polynomial {
    /// The reference's initialisation for `dim` features: every log-parameter 0
    /// (`c_d = c_0 = b_d = 1`), and `a_d = 2` for its factor-2 quirk (see the type's
    /// docs). `degree` is 1 or 2; 0 gives `None`.
    pub fn reference_initial(dim: usize, degree: usize) -> Option<Polynomial> {
        (degree > 0).then(|| Polynomial {
            linear: vec![1.0; dim],
            offset: 1.0,
            quadratic: (degree > 1).then(|| Quadratic {
                a: vec![2.0; dim],
                b: vec![1.0; dim],
            }),
        })
    }

    /// 1, or 2 with a quadratic part.
    pub fn degree(&self) -> usize {
        if self.quadratic.is_some() { 2 } else { 1 }
    }

    /// Whether every scale vector has `dim` entries.
    pub fn has_dim(&self, dim: usize) -> bool {
        self.linear.len() == dim
            && self
                .quadratic
                .as_ref()
                .is_none_or(|q| q.a.len() == dim && q.b.len() == dim)
    }

    /// `k_P(a, b) = k1 (+ k2)`.
    pub fn eval(&self, a: &[f64], b: &[f64]) -> f64 {
        let k1 = scaled_dot(&self.linear, a, b) + self.offset * self.offset;
        match &self.quadratic {
            None => k1,
            Some(q) => k1 + scaled_dot(&q.a, a, b) * scaled_dot(&q.b, a, b),
        }
    }

    /// Named values for reports (`poly_linear[u]`, `poly_offset`, `poly_a[u]`, `poly_b[u]`).
    fn named(&self, feature_names: &[String], out: &mut Vec<(String, f64)>) {
        let name = |d: usize| feature_names.get(d).cloned().unwrap_or_else(|| d.to_string());
        let mut push = |prefix: &str, v: &[f64]| {
            out.extend(
                v.iter()
                    .enumerate()
                    .map(|(d, &s)| (format!("{prefix}[{}]", name(d)), s)),
            );
        };
        push("poly_linear", &self.linear);
        if let Some(q) = &self.quadratic {
            push("poly_a", &q.a);
            push("poly_b", &q.b);
        }
        out.push(("poly_offset".into(), self.offset));
    }
}

impl SeArd {
    /// `k(a, b)`: the SE part plus the polynomial part if there is one.
    pub fn eval(&self, a: &[f64], b: &[f64]) -> f64 {
        let d2: f64 = a
            .iter()
            .zip(b)
            .zip(&self.lengthscales)
            .map(|((x, y), l)| ((x - y) / l).powi(2))
            .sum();
        let se = self.signal_std * self.signal_std * (-d2).exp();
        match &self.polynomial {
            None => se,
            Some(p) => se + p.eval(a, b),
        }
    }

    /// The prior variance `k(z, z)`: `λ²` for the SE kernel alone; with a polynomial
    /// part it depends on `z`.
    pub fn prior_variance(&self, z: &[f64]) -> f64 {
        let se = self.signal_std * self.signal_std;
        match &self.polynomial {
            None => se,
            Some(p) => se + p.eval(z, z),
        }
    }

    /// The degree of the polynomial part (0 = none).
    pub fn polynomial_degree(&self) -> usize {
        self.polynomial.as_ref().map_or(0, Polynomial::degree)
    }

    /// Named values for reports, with feature names for the per-feature scales.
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
        if let Some(p) = &self.polynomial {
            p.named(feature_names, &mut out);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomial_kernel_matches_its_formula_and_the_reference_initialisation() {
        let (x, y) = ([0.5, -1.0, 2.0], [1.5, 0.25, -0.5]);
        let p = Polynomial {
            linear: vec![0.5, 2.0, 1.5],
            offset: 0.7,
            quadratic: Some(Quadratic {
                a: vec![1.2, 0.3, 0.9],
                b: vec![0.4, 1.1, 2.0],
            }),
        };
        // x_d y_d = [0.75, −0.25, −1]; the squared scales written out.
        let xy = [0.75, -0.25, -1.0];
        let dot = |s2: [f64; 3]| s2[0] * xy[0] + s2[1] * xy[1] + s2[2] * xy[2];
        let k1 = dot([0.25, 4.0, 2.25]) + 0.49;
        let (fa, fb) = (dot([1.44, 0.09, 0.81]), dot([0.16, 1.21, 4.0]));
        assert!((p.eval(&x, &y) - (k1 + fa * fb)).abs() < 1e-14);
        // The reference's initial kernel: x·y + 1 + 4 (x·y)².
        let init = Polynomial::reference_initial(3, 2).unwrap();
        let xdy = dot([1.0; 3]);
        assert!((init.eval(&x, &y) - (xdy + 1.0 + 4.0 * xdy * xdy)).abs() < 1e-13);
        assert_eq!(Polynomial::reference_initial(3, 1).unwrap().degree(), 1);
        assert!(Polynomial::reference_initial(3, 0).is_none());
        let h = SeArd {
            lengthscales: vec![1.0; 3],
            signal_std: 0.5,
            noise_std: 0.1,
            polynomial: Some(p.clone()),
        };
        assert!((h.prior_variance(&x) - h.eval(&x, &x)).abs() < 1e-13);
        assert!((h.prior_variance(&x) - 0.25 - p.eval(&x, &x)).abs() < 1e-14);
    }
}
