//! Hyperparameter fitting by maximising the log marginal likelihood with analytic
//! gradients.
//!
//! The unconstrained parameters are `θ = [log ℓ_1..log ℓ_D, log λ, ρ]` with
//! `σ_n² = σ_min² + e^{2ρ}`, which keeps the noise above its lower bound without a
//! constrained optimiser (`log λ` only with `train_signal`). A polynomial kernel part
//! inserts its log-scales before `ρ`: `log c_1..log c_D, log c_0` (degree 1), then
//! `log a_1..log a_D, log b_1..log b_D` (degree 2), with
//!
//! ```text
//! ∂K_ij/∂log c_d = 2 c_d² z_id z_jd,          ∂K_ij/∂log c_0 = 2 c_0²
//! ∂K_ij/∂log a_d = 2 a_d² z_id z_jd · B_ij,   B_ij = Σ_d b_d² z_id z_jd
//! ∂K_ij/∂log b_d = 2 b_d² z_id z_jd · A_ij,   A_ij = Σ_d a_d² z_id z_jd
//! ```
//!
//! The loss is the negative log marginal likelihood
//!
//! ```text
//! L(θ) = ½ yᵀΓ⁻¹y + ½ log|Γ| + ½ N log 2π,   Γ = K + σ_n² I
//! ∂L/∂θ_k = ½ tr((Γ⁻¹ − ααᵀ) ∂Γ/∂θ_k),      α = Γ⁻¹y
//! ```

use ebpilco_api::Observer;
use ebpilco_api::optim::{Adam, Lbfgs, LineSearch, Objective};
use faer::Mat;
use serde::{Deserialize, Serialize};

use crate::kernel::{Polynomial, Quadratic, SeArd};
use crate::linalg;

/// How the hyperparameters are optimised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "snake_case", deny_unknown_fields)]
pub enum FitMethod {
    /// L-BFGS (the default): converges in tens of iterations.
    Lbfgs {
        /// Iteration cap.
        #[serde(default = "default_lbfgs_iterations")]
        max_iterations: usize,
        /// Relative decrease of the loss at which to stop.
        #[serde(default = "default_value_tolerance")]
        value_tolerance: f64,
        /// `armijo` (default) or `strong_wolfe` (`ebpilco bench fit` compares them).
        #[serde(default, skip_serializing_if = "LineSearch::is_armijo")]
        line_search: LineSearch,
    },
    /// Full-batch Adam, the MC-PILCO reference's schedule (lr 0.01, 1501 epochs).
    Adam {
        /// Learning rate.
        #[serde(default = "default_adam_lr")]
        lr: f64,
        /// Number of steps.
        #[serde(default = "default_adam_epochs")]
        epochs: usize,
    },
}

fn default_lbfgs_iterations() -> usize {
    200
}
fn default_value_tolerance() -> f64 {
    1e-9
}
fn default_adam_lr() -> f64 {
    0.01
}
fn default_adam_epochs() -> usize {
    1501
}

impl Default for FitMethod {
    fn default() -> Self {
        FitMethod::Lbfgs {
            max_iterations: default_lbfgs_iterations(),
            value_tolerance: default_value_tolerance(),
            line_search: LineSearch::Armijo,
        }
    }
}

/// The negative log marginal likelihood of one GP as an [`Objective`].
pub struct NegLogLikelihood<'a> {
    y: &'a [f64],
    /// Squared differences per feature, `D` matrices of `N × N` (lower triangle used).
    diff2: Vec<Mat<f64>>,
    min_noise_var: f64,
    train_signal: bool,
    fixed_log_signal: f64,
    /// Degree of the polynomial part (0 = none).
    degree: usize,
    /// Products per feature `z_id z_jd`, `D` matrices of `N × N` (lower triangle
    /// used); empty without a polynomial part.
    prod: Vec<Mat<f64>>,
}

impl<'a> NegLogLikelihood<'a> {
    /// The loss for features `z` (`N × D` row-major) and targets `y`.
    pub fn new(
        z: &[f64],
        y: &'a [f64],
        dim: usize,
        min_noise_std: f64,
        train_signal: bool,
        signal_std: f64,
    ) -> Self {
        let n = y.len();
        let diff2 = (0..dim)
            .map(|d| Mat::from_fn(n, n, |i, j| (z[i * dim + d] - z[j * dim + d]).powi(2)))
            .collect();
        NegLogLikelihood {
            y,
            diff2,
            min_noise_var: min_noise_std * min_noise_std,
            train_signal,
            fixed_log_signal: signal_std.ln(),
            degree: 0,
            prod: Vec::new(),
        }
    }

    /// The same loss with a polynomial kernel part of `degree` (0 = none, 1, 2) on the
    /// features `z` given to [`Self::new`].
    pub fn with_polynomial(mut self, z: &[f64], degree: usize) -> Self {
        let (n, dim) = (self.y.len(), self.diff2.len());
        self.degree = degree.min(2);
        self.prod = if degree == 0 {
            Vec::new()
        } else {
            (0..dim)
                .map(|d| Mat::from_fn(n, n, |i, j| z[i * dim + d] * z[j * dim + d]))
                .collect()
        };
        self
    }

    /// Index of the first polynomial log-scale in `θ`.
    fn poly_start(&self) -> usize {
        self.diff2.len() + usize::from(self.train_signal)
    }

    /// Unconstrained parameters of `h`.
    pub fn to_theta(&self, h: &SeArd) -> Vec<f64> {
        let mut t: Vec<f64> = h.lengthscales.iter().map(|l| l.ln()).collect();
        if self.train_signal {
            t.push(h.signal_std.ln());
        }
        let dim = self.diff2.len();
        if self.degree > 0 {
            let init = Polynomial::reference_initial(dim, self.degree).expect("degree > 0");
            let p = h.polynomial.as_ref().unwrap_or(&init);
            t.extend(p.linear.iter().map(|c| c.ln()));
            t.push(p.offset.ln());
            if self.degree > 1 {
                let q = p
                    .quadratic
                    .as_ref()
                    .or(init.quadratic.as_ref())
                    .expect("degree 2");
                t.extend(q.a.iter().chain(&q.b).map(|s| s.ln()));
            }
        }
        let excess =
            (h.noise_std * h.noise_std - self.min_noise_var).max(1e-30 * self.min_noise_var.max(1e-300));
        t.push(0.5 * excess.ln());
        t
    }

    /// Hyperparameters at `θ`.
    pub fn from_theta(&self, t: &[f64]) -> SeArd {
        let dim = self.diff2.len();
        let log_signal = if self.train_signal {
            t[dim]
        } else {
            self.fixed_log_signal
        };
        SeArd {
            lengthscales: t[..dim].iter().map(|v| v.exp()).collect(),
            signal_std: log_signal.exp(),
            noise_std: (self.min_noise_var + (2.0 * t[t.len() - 1]).exp()).sqrt(),
            polynomial: (self.degree > 0).then(|| self.polynomial_from_theta(t)),
        }
    }

    #[inline(never)]
    fn polynomial_from_theta(&self, t: &[f64]) -> Polynomial {
        let (dim, s) = (self.diff2.len(), self.poly_start());
        let exp = |v: &[f64]| v.iter().map(|x| x.exp()).collect::<Vec<f64>>();
        Polynomial {
            linear: exp(&t[s..s + dim]),
            offset: t[s + dim].exp(),
            quadratic: (self.degree > 1).then(|| Quadratic {
                a: exp(&t[s + dim + 1..s + 2 * dim + 1]),
                b: exp(&t[s + 2 * dim + 1..s + 3 * dim + 1]),
            }),
        }
    }

    /// Adds the polynomial part of `h` to the lower triangle of `gamma`.
    #[inline(never)]
    fn add_polynomial(&self, p: &Polynomial, gamma: &mut Mat<f64>) {
        let (n, dim) = (self.y.len(), self.diff2.len());
        let offset2 = p.offset * p.offset;
        let sq = |v: &[f64]| v.iter().map(|s| s * s).collect::<Vec<f64>>();
        let c2 = sq(&p.linear);
        let ab2 = p.quadratic.as_ref().map(|q| (sq(&q.a), sq(&q.b)));
        for j in 0..n {
            for i in j..n {
                let mut k = offset2;
                for d in 0..dim {
                    k += c2[d] * self.prod[d][(i, j)];
                }
                if let Some((a2, b2)) = &ab2 {
                    let (fa, fb) = factors(&self.prod, a2, b2, i, j);
                    k += fa * fb;
                }
                gamma[(i, j)] += k;
            }
        }
    }

    /// Adds `∂L/∂(polynomial log-scales)` into `grad[s..]` given `Γ⁻¹` and `α`, via
    /// `W = Γ⁻¹ − ααᵀ`. (Kept out of line, so that the SE loops of
    /// `value_and_gradient` compile as they did without the polynomial part.)
    #[inline(never)]
    fn polynomial_gradient(&self, p: &Polynomial, inv: &Mat<f64>, alpha: &[f64], grad: &mut [f64]) {
        let n = self.y.len();
        let w = Mat::from_fn(n, n, |i, j| {
            if i >= j {
                inv[(i, j)] - alpha[i] * alpha[j]
            } else {
                0.0
            }
        });
        let (n, dim, s) = (self.y.len(), self.diff2.len(), self.poly_start());
        let sq = |v: &[f64]| v.iter().map(|s| s * s).collect::<Vec<f64>>();
        let c2 = sq(&p.linear);
        let ab2 = p.quadratic.as_ref().map(|q| (sq(&q.a), sq(&q.b)));
        let mut sum_w = 0.0;
        for j in 0..n {
            for i in j..n {
                // ½ Σ_ij W_ij ∂Γ_ij/∂log s = Σ_{i≥j} weight · W_ij · s² (∂-free factor).
                let ww = if i == j { w[(i, j)] } else { 2.0 * w[(i, j)] };
                sum_w += ww;
                let ab = ab2.as_ref().map(|(a2, b2)| factors(&self.prod, a2, b2, i, j));
                for d in 0..dim {
                    let pr = ww * self.prod[d][(i, j)];
                    grad[s + d] += pr * c2[d];
                    if let (Some((a2, b2)), Some((fa, fb))) = (&ab2, ab) {
                        grad[s + dim + 1 + d] += pr * a2[d] * fb;
                        grad[s + 2 * dim + 1 + d] += pr * b2[d] * fa;
                    }
                }
            }
        }
        grad[s + dim] += sum_w * p.offset * p.offset;
    }
}

/// `(A_ij, B_ij) = (Σ_d a_d² z_id z_jd, Σ_d b_d² z_id z_jd)` from the products.
fn factors(prod: &[Mat<f64>], a2: &[f64], b2: &[f64], i: usize, j: usize) -> (f64, f64) {
    let (mut fa, mut fb) = (0.0, 0.0);
    for d in 0..prod.len() {
        fa += a2[d] * prod[d][(i, j)];
        fb += b2[d] * prod[d][(i, j)];
    }
    (fa, fb)
}

impl Objective for NegLogLikelihood<'_> {
    fn value_and_gradient(&mut self, t: &[f64], grad: &mut [f64]) -> f64 {
        let (n, dim) = (self.y.len(), self.diff2.len());
        let h = self.from_theta(t);
        let inv_ls2: Vec<f64> = h.lengthscales.iter().map(|l| 1.0 / (l * l)).collect();
        let signal_var = h.signal_std * h.signal_std;
        let noise_var = h.noise_std * h.noise_std;
        let mut k = Mat::zeros(n, n);
        for j in 0..n {
            for i in j..n {
                let e: f64 = (0..dim).map(|d| self.diff2[d][(i, j)] * inv_ls2[d]).sum();
                k[(i, j)] = signal_var * (-e).exp();
            }
        }
        // `k` keeps the SE part (its gradients need it); Γ adds the polynomial part.
        let mut gamma = k.clone();
        if let Some(p) = &h.polynomial {
            self.add_polynomial(p, &mut gamma);
        }
        for i in 0..n {
            gamma[(i, i)] += noise_var;
        }
        let Some(l) = linalg::cholesky(&gamma) else {
            return f64::INFINITY;
        };
        let mut alpha = self.y.to_vec();
        linalg::solve_cholesky(&l, &mut alpha);
        let log_det: f64 = (0..n).map(|i| l[(i, i)].ln()).sum::<f64>() * 2.0;
        let fit: f64 = self.y.iter().zip(&alpha).map(|(a, b)| a * b).sum();
        let value = 0.5 * (fit + log_det + n as f64 * (2.0 * std::f64::consts::PI).ln());
        // W = Γ⁻¹ − ααᵀ; ∂L/∂θ = ½ Σ_ij W_ij ∂Γ_ij/∂θ (symmetric: off-diagonal twice).
        let inv = linalg::inverse_from_cholesky(&l);
        grad.iter_mut().for_each(|g| *g = 0.0);
        // The polynomial entries of the gradient first: they are disjoint from the SE
        // ones, and the SE loop below then compiles as it did without them.
        if let Some(p) = &h.polynomial {
            self.polynomial_gradient(p, &inv, &alpha, grad);
        }
        let mut trace_w = 0.0;
        let mut sum_wk = 0.0;
        for j in 0..n {
            for i in j..n {
                let w = inv[(i, j)] - alpha[i] * alpha[j];
                let weight = if i == j { 1.0 } else { 2.0 };
                let wk = weight * w * k[(i, j)];
                sum_wk += wk;
                if i == j {
                    trace_w += w;
                } else {
                    // ∂K/∂log ℓ_d = 2 K Δ²/ℓ_d² (zipped slices: no bounds checks, the
                    // same arithmetic as indexing)
                    for ((g, d2), il) in grad[..dim].iter_mut().zip(&self.diff2).zip(&inv_ls2) {
                        *g += wk * d2[(i, j)] * il;
                    }
                }
            }
        }
        if self.train_signal {
            grad[dim] = sum_wk; // ½ Σ W ∘ 2K
        }
        let excess = noise_var - self.min_noise_var;
        grad[t.len() - 1] = trace_w * excess; // ½ tr(W) · 2 e^{2ρ}
        if value.is_finite() { value } else { f64::INFINITY }
    }
}

/// Result of fitting one GP's hyperparameters.
#[derive(Debug, Clone)]
pub struct HyperFit {
    /// The fitted hyperparameters.
    pub hyper: SeArd,
    /// Log marginal likelihood there.
    pub log_marginal_likelihood: f64,
    /// Optimiser iterations.
    pub iterations: usize,
}

/// How [`fit_hyperparameters`] fits (the GP config's keys of the same names).
#[derive(Debug, Clone, Copy)]
pub struct FitSettings<'a> {
    /// The optimiser.
    pub method: &'a FitMethod,
    /// Floor of the noise std.
    pub min_noise_std: f64,
    /// Whether the signal std is fitted (else kept at `init`'s).
    pub train_signal: bool,
}

/// Optimises `init` on features `z` (`N × D`) and targets `y`, including the scales of
/// its polynomial part if it has one.
pub fn fit_hyperparameters(
    z: &[f64],
    y: &[f64],
    init: &SeArd,
    settings: FitSettings,
    task: &str,
    observer: &mut dyn Observer,
) -> HyperFit {
    let FitSettings {
        method,
        min_noise_std,
        train_signal,
    } = settings;
    let mut nll = NegLogLikelihood::new(
        z,
        y,
        init.lengthscales.len(),
        min_noise_std,
        train_signal,
        init.signal_std,
    )
    .with_polynomial(z, init.polynomial_degree());
    let theta0 = nll.to_theta(init);
    let (theta, value, iterations) = match *method {
        FitMethod::Lbfgs {
            max_iterations,
            value_tolerance,
            line_search,
        } => {
            let opt = Lbfgs {
                max_iterations,
                value_tolerance,
                gradient_tolerance: 1e-7,
                memory: 10,
                line_search,
            };
            let m = opt.minimize(&mut nll, &theta0, task, observer);
            (m.x, m.value, m.iterations)
        }
        FitMethod::Adam { lr, epochs } => {
            let mut theta = theta0.clone();
            let mut grad = vec![0.0; theta.len()];
            let mut adam = Adam::new(theta.len(), lr);
            let (mut best, mut best_theta) = (f64::INFINITY, theta.clone());
            for epoch in 0..epochs {
                let v = nll.value_and_gradient(&theta, &mut grad);
                if !v.is_finite() {
                    break; // Keep the best finite point so far.
                }
                if v < best {
                    best = v;
                    best_theta.clone_from(&theta);
                }
                observer.progress(&ebpilco_api::Progress {
                    solver: "adam",
                    task,
                    iteration: epoch,
                    value: v,
                });
                adam.step(&mut theta, &grad);
            }
            (best_theta, best, epochs)
        }
    };
    HyperFit {
        hyper: nll.from_theta(&theta),
        log_marginal_likelihood: -value,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_central_differences() {
        let dim = 2;
        let z: Vec<f64> = (0..16).map(|i| ((i * 7919) % 13) as f64 / 6.0 - 1.0).collect();
        let y: Vec<f64> = (0..8)
            .map(|i| (z[2 * i] * 2.0).sin() + 0.3 * z[2 * i + 1])
            .collect();
        for degree in [0, 1, 2] {
            for train_signal in [true, false] {
                let mut f =
                    NegLogLikelihood::new(&z, &y, dim, 1e-3, train_signal, 0.8).with_polynomial(&z, degree);
                // Polynomial scales away from 1 so that every term of the gradient matters.
                let polynomial = (degree > 0).then(|| Polynomial {
                    linear: vec![0.6, 1.4],
                    offset: 0.5,
                    quadratic: (degree > 1).then(|| Quadratic {
                        a: vec![0.9, 0.4],
                        b: vec![1.3, 0.7],
                    }),
                });
                let h = SeArd {
                    lengthscales: vec![0.7, 1.3],
                    signal_std: 0.8,
                    noise_std: 0.2,
                    polynomial: polynomial.clone(),
                };
                let t = f.to_theta(&h);
                assert_eq!(t.len(), 3 + usize::from(train_signal) + [0, 3, 7][degree]);
                let back = f.from_theta(&t);
                assert!((back.noise_std - 0.2).abs() < 1e-12 && (back.lengthscales[1] - 1.3).abs() < 1e-12);
                if let (Some(p), Some(b)) = (&polynomial, &back.polynomial) {
                    assert!((b.offset - p.offset).abs() < 1e-12 && (b.linear[1] - p.linear[1]).abs() < 1e-12);
                    if let (Some(q), Some(bq)) = (&p.quadratic, &b.quadratic) {
                        assert!((bq.a[0] - q.a[0]).abs() < 1e-12 && (bq.b[1] - q.b[1]).abs() < 1e-12);
                    }
                }
                assert_eq!(back.polynomial_degree(), degree);
                let mut g = vec![0.0; t.len()];
                f.value_and_gradient(&t, &mut g);
                for k in 0..t.len() {
                    let (mut tp, mut tm) = (t.clone(), t.clone());
                    tp[k] += 1e-6;
                    tm[k] -= 1e-6;
                    let mut scratch = vec![0.0; t.len()];
                    let fd = (f.value_and_gradient(&tp, &mut scratch)
                        - f.value_and_gradient(&tm, &mut scratch))
                        / 2e-6;
                    assert!(
                        (fd - g[k]).abs() < 1e-6 * fd.abs().max(1.0),
                        "degree {degree}, train_signal {train_signal}, θ[{k}]: analytic {} fd {fd}",
                        g[k]
                    );
                }
            }
        }
    }
}
