//! Pretraining of the RBF policy on demonstrations (the paper's "Pretraining"):
//! the pre-squash sum of the policy is linear in its weights, `a = Φ(X) w`, so the
//! unsquashed demonstrated inputs `Y` give a regression problem in `w`.
//!
//! - [`least_squares_weights`]: the exact least-squares `w` (minimum-norm, via SVD,
//!   since basis functions far from every demonstration make `Φ` rank-deficient);
//! - [`BayesianObjective`]: with `w ~ N(μ_w, Σ_w)`, `Σ_w = diag(s²)`,
//!   `Γ = Φ Σ_w Φᵀ + σ² I` and `e = Y − Φ μ_w`, the paper's objective
//!   `½ eᵀ Γ⁻¹ e + c log|Γ|` over `μ_w` (exactly, in closed form), `s`, `σ`, the
//!   centres and the lengthscales (by L-BFGS).
//!
//! `Γ` is `N × N` (600 × 600 for ten 3 s trajectories) but of rank `M` plus the
//! noise; everything goes through the `M × M` matrix `B̃ = I + Q`,
//! `Q = σ⁻² Σ_w^½ ΦᵀΦ Σ_w^½` (Woodbury): `Γ⁻¹ = σ⁻² (I − σ⁻² Φ Σ_w^½ B̃⁻¹ Σ_w^½ Φᵀ)`,
//! `log|Γ| = log|B̃| + N log σ²`, `tr Γ⁻¹ = σ⁻² (N − tr(B̃⁻¹Q))`, and
//! `Γ⁻¹ Φ Σ_w = σ⁻² Φ Σ_w^½ B̃⁻¹ Σ_w^½`; one evaluation costs `O(N M² + M³)`. (The
//! same identities written with `B = Σ_w⁻¹ + σ⁻² ΦᵀΦ` lose the gradient in `Σ_w`
//! to cancellation once `Σ_w` is small, which the optimum drives it towards.)

use nalgebra::{DMatrix, DVector};

/// Activations `Φ` (`N × M`) of the basis with `centres` (`M × D` row-major) and
/// `log_lengthscales` (`D`) at the policy inputs `z` (`N × D` row-major):
/// `Φ_ni = exp(−Σ_d (z_nd − c_id)² / ℓ_d²)`.
pub fn design_matrix(z: &[f64], centres: &[f64], log_lengthscales: &[f64]) -> DMatrix<f64> {
    let d = log_lengthscales.len();
    let (n, m) = (z.len() / d, centres.len() / d);
    let inv_l2: Vec<f64> = log_lengthscales.iter().map(|l| (-2.0 * l).exp()).collect();
    DMatrix::from_fn(n, m, |r, i| {
        let (zr, c) = (&z[r * d..(r + 1) * d], &centres[i * d..(i + 1) * d]);
        let d2: f64 = (0..d).map(|k| (zr[k] - c[k]).powi(2) * inv_l2[k]).sum();
        (-d2).exp()
    })
}

/// Reverse mode of [`design_matrix`]: given `∂L/∂Φ` (`g`, `N × M`) and `Φ`, adds
/// `∂L/∂centres` and `∂L/∂log ℓ`.
pub fn design_backward(
    z: &[f64],
    centres: &[f64],
    log_lengthscales: &[f64],
    phi: &DMatrix<f64>,
    g: &DMatrix<f64>,
    d_centres: &mut [f64],
    d_log_lengthscales: &mut [f64],
) {
    let d = log_lengthscales.len();
    let (n, m) = (phi.nrows(), phi.ncols());
    let inv_l2: Vec<f64> = log_lengthscales.iter().map(|l| (-2.0 * l).exp()).collect();
    for i in 0..m {
        let c = &centres[i * d..(i + 1) * d];
        for r in 0..n {
            // ∂Φ_ri/∂c_ik = 2 Φ (z − c)/ℓ², ∂Φ_ri/∂log ℓ_k = 2 Φ (z − c)²/ℓ².
            let h = 2.0 * g[(r, i)] * phi[(r, i)];
            if h == 0.0 {
                continue;
            }
            let zr = &z[r * d..(r + 1) * d];
            for k in 0..d {
                let diff = zr[k] - c[k];
                d_centres[i * d + k] += h * diff * inv_l2[k];
                d_log_lengthscales[k] += h * diff * diff * inv_l2[k];
            }
        }
    }
}

/// The minimum-norm least-squares solution of `Φ w = y` (singular values below
/// `1e-12 ×` the largest are treated as zero).
pub fn least_squares_weights(phi: &DMatrix<f64>, y: &[f64]) -> Vec<f64> {
    let svd = phi.clone().svd(true, true);
    let cutoff = 1e-12 * svd.singular_values.max();
    let rhs = DVector::from_column_slice(y);
    match svd.solve(&rhs, cutoff) {
        Ok(w) => w.as_slice().to_vec(),
        // Only when U or Vᵀ were not computed, which they are.
        Err(_) => vec![0.0; phi.ncols()],
    }
}

/// The Bayesian pretraining objective with `μ_w` minimised out: a function of one
/// flat vector `[log ℓ (D), centres (M·D), then per input k: log s (M), log σ (1)]`,
/// summed over the inputs (which share the basis). For given `Σ_w`, `σ` and basis
/// the objective is quadratic in `μ_w`, so each evaluation uses its exact minimiser
/// `μ*` (generalised least squares) and, by the envelope theorem, the gradient with
/// respect to the rest is the partial one at `μ*`. (Left to the optimiser, `μ_w`
/// hardly moves: once `Σ_w` explains the data the objective is nearly flat in it,
/// and `w = μ_w` would then not fit the demonstrations.)
///
/// `μ_w` carries a weak prior `N(0, (10 σ_y)² I)` (`½ ε ‖μ_w‖²`, `ε = 1/(10 σ_y)²`)
/// so that `μ*` is unique when basis functions see no data.
///
/// With a dropout ridge `ρ = p/(1−p)` the objective adds `½ ρ σ⁻² Σ_i μ_i² ‖φ_i‖²`:
/// the expected increase of `½σ⁻²‖y − Φ D w‖²` over independent dropout masks `D`
/// (one per point and basis function, survivors scaled by `1/(1−p)`). It stays
/// quadratic in `μ_w`, so `μ*` remains exact.
///
/// Implements [`ebpilco_api::optim::Objective`]; a failed factorisation gives `+∞`
/// (the line search backs off).
#[derive(Debug, Clone)]
pub struct BayesianObjective {
    /// Policy inputs `z`, `N × D` row-major.
    pub z: Vec<f64>,
    /// Unsquashed targets, one column of `N` per input.
    pub targets: Vec<Vec<f64>>,
    /// Number of basis functions `M`.
    pub basis: usize,
    /// Weight `c` of the log-determinant.
    pub logdet_weight: f64,
    /// Lower bound on `log σ` per input (soft: the objective uses `max`).
    pub min_log_noise: Vec<f64>,
    /// Precision `ε` of the weak prior on `μ_w`, per input.
    pub mean_precision: Vec<f64>,
    /// Dropout ridge `ρ = p/(1−p)` (0: none).
    pub dropout_ridge: f64,
}

/// One input's share of an evaluation.
struct InputTerms {
    value: f64,
    mu: DVector<f64>,
}

impl BayesianObjective {
    /// Policy-input dimension `D`.
    pub fn dim(&self) -> usize {
        self.z.len() / self.points().max(1)
    }

    /// Number of demonstrations `N`.
    pub fn points(&self) -> usize {
        self.targets.first().map_or(0, Vec::len)
    }

    /// Length of the flat parameter vector.
    pub fn len(&self) -> usize {
        let (d, m) = (self.dim(), self.basis);
        d + m * d + self.targets.len() * (m + 1)
    }

    /// Whether the parameter vector is empty (never, for a valid objective).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The minimising `μ_w` of every input at `theta` (the pretrained weights), or
    /// `None` if a factorisation fails there.
    pub fn weights(&self, theta: &[f64]) -> Option<Vec<Vec<f64>>> {
        let mut grad = vec![0.0; self.len()];
        self.run(theta, &mut grad).map(|(_, mus)| mus)
    }

    /// The objective and its gradient (written to `grad`).
    pub fn evaluate(&self, theta: &[f64], grad: &mut [f64]) -> f64 {
        self.run(theta, grad).map_or(f64::INFINITY, |(v, _)| v)
    }

    fn run(&self, theta: &[f64], grad: &mut [f64]) -> Option<(f64, Vec<Vec<f64>>)> {
        let (d, m, n) = (self.dim(), self.basis, self.points());
        let (log_l, rest) = theta.split_at(d);
        let (centres, per_input) = rest.split_at(m * d);
        grad.fill(0.0);
        let phi = design_matrix(&self.z, centres, log_l);
        let gram = crate::pretrain_kernels::gram(&phi);
        let mut d_phi = DMatrix::<f64>::zeros(n, m);
        let (mut total, mut mus) = (0.0, Vec::new());
        for k in 0..self.targets.len() {
            let block = &per_input[k * (m + 1)..(k + 1) * (m + 1)];
            let g = &mut grad[d + m * d + k * (m + 1)..d + m * d + (k + 1) * (m + 1)];
            let terms = self.input_terms(k, block, &phi, &gram, &mut d_phi, g)?;
            total += terms.value;
            mus.push(terms.mu.as_slice().to_vec());
        }
        let (g_log_l, g_rest) = grad.split_at_mut(d);
        design_backward(
            &self.z,
            centres,
            log_l,
            &phi,
            &d_phi,
            &mut g_rest[..m * d],
            g_log_l,
        );
        Some((total, mus))
    }

    /// Input `k`: its value and `μ*`; writes the gradient of its `[log s, log σ]`
    /// block into `g` and adds its `∂L/∂Φ` into `d_phi`.
    fn input_terms(
        &self,
        k: usize,
        block: &[f64],
        phi: &DMatrix<f64>,
        gram: &DMatrix<f64>,
        d_phi: &mut DMatrix<f64>,
        g: &mut [f64],
    ) -> Option<InputTerms> {
        let (m, n, c) = (self.basis, self.points(), self.logdet_weight);
        let y: &[f64] = &self.targets[k];
        let (log_s, log_sigma) = block.split_at(m);
        // A soft floor on σ: below it the objective is flat in log σ.
        let floored = log_sigma[0] < self.min_log_noise[k];
        let log_sigma = log_sigma[0].max(self.min_log_noise[k]);
        let sd: Vec<f64> = log_s.iter().map(|v| v.exp()).collect();
        let sigma2 = (2.0 * log_sigma).exp();
        let inv_s2 = 1.0 / sigma2;
        // Q = σ⁻² S^½ ΦᵀΦ S^½ and B̃ = I + Q (eigenvalues ≥ 1 whatever the scale of Σ_w).
        let q = DMatrix::from_fn(m, m, |i, j| inv_s2 * sd[i] * gram[(i, j)] * sd[j]);
        let mut b = q.clone();
        for i in 0..m {
            b[(i, i)] += 1.0;
        }
        let chol = b.cholesky()?;
        let b_inv = crate::pretrain_kernels::cholesky_inverse(chol.l_dirty());
        let logdet_b: f64 = 2.0 * chol.l_dirty().diagonal().iter().map(|v| v.ln()).sum::<f64>();
        // diag(B̃⁻¹ Q), without forming the product.
        let b_inv_q: Vec<f64> = (0..m)
            .map(|i| b_inv.row(i).dot(&q.column(i).transpose()))
            .collect();
        // μ* = (ΦᵀΓ⁻¹Φ + εI)⁻¹ ΦᵀΓ⁻¹y with ΦᵀΓ⁻¹ = σ⁻² S^-½ B̃⁻¹ S^½ Φᵀ (no cancellation).
        let gls = |v: &DMatrix<f64>| -> DMatrix<f64> {
            let mut t = v.clone();
            for i in 0..m {
                t.row_mut(i).scale_mut(sd[i]);
            }
            let mut t = &b_inv * t;
            for i in 0..m {
                t.row_mut(i).scale_mut(inv_s2 / sd[i]);
            }
            t
        };
        let mut a = gls(gram);
        a = (&a + a.transpose()) * 0.5;
        let eps = self.mean_precision[k];
        // Dropout ridge: ρσ⁻²‖φ_i‖² on the diagonal.
        let ridge: Vec<f64> = (0..m)
            .map(|i| self.dropout_ridge * inv_s2 * gram[(i, i)])
            .collect();
        for i in 0..m {
            a[(i, i)] += eps + ridge[i];
        }
        let rhs = gls(&DMatrix::from_column_slice(
            m,
            1,
            phi.tr_mul(&DVector::from_column_slice(y)).as_slice(),
        ));
        let mu = a.cholesky()?.solve(&rhs).column(0).into_owned();

        let e = DVector::from_column_slice(y) - phi * &mu;
        let r = phi.tr_mul(&e);
        // ½ eᵀΓ⁻¹e = min_v ½σ⁻²‖e − Φ S^½ v‖² + ½‖v‖², at v* = σ⁻² B̃⁻¹ S^½ Φᵀe: two
        // non-negative terms, where eᵀ(Γ⁻¹e) written out is a difference of large ones.
        let v_star = chol.solve(&DVector::from_fn(m, |i, _| inv_s2 * sd[i] * r[i]));
        let s_v = DVector::from_fn(m, |i, _| sd[i] * v_star[i]);
        let residual = &e - phi * &s_v;
        // α = Γ⁻¹e = σ⁻² (e − Φ S^½ v*), and Φᵀα.
        let alpha = &residual * inv_s2;
        let phi_t_alpha = (&r - gram * &s_v) * inv_s2;
        let quad = inv_s2 * residual.norm_squared() + v_star.norm_squared();
        let logdet = logdet_b + n as f64 * 2.0 * log_sigma;
        let ridge_value = 0.5 * (0..m).map(|i| ridge[i] * mu[i] * mu[i]).sum::<f64>();
        let value = 0.5 * quad + c * logdet + 0.5 * eps * mu.norm_squared() + ridge_value;

        let (g_log_s, g_log_sigma) = g.split_at_mut(m);
        for i in 0..m {
            // ∂L/∂log s_i = 2 S_ii ∂L/∂S_ii = 2c (B̃⁻¹Q)_ii − S_ii (Φᵀα)_i².
            g_log_s[i] = 2.0 * c * b_inv_q[i] - sd[i] * sd[i] * phi_t_alpha[i].powi(2);
        }
        // ∂L/∂σ² = c tr Γ⁻¹ − ½ αᵀα, tr Γ⁻¹ = σ⁻² (N − tr(B̃⁻¹Q)).
        let tr = b_inv_q.iter().sum::<f64>();
        let d_sigma2 = c * inv_s2 * (n as f64 - tr) - 0.5 * alpha.dot(&alpha);
        // The ridge term scales as σ⁻²: its ∂/∂log σ is −2 times its value.
        g_log_sigma[0] = if floored {
            0.0
        } else {
            2.0 * sigma2 * d_sigma2 - 2.0 * ridge_value
        };
        // ∂L/∂Φ = 2c σ⁻² Φ S^½ B̃⁻¹ S^½ − α (Σ_w Φᵀα + μ)ᵀ.
        let v = DVector::from_fn(m, |i, _| sd[i] * sd[i] * phi_t_alpha[i] + mu[i]);
        let scaled = DMatrix::from_fn(m, m, |i, j| sd[i] * b_inv[(i, j)] * sd[j]);
        *d_phi += (phi * scaled) * (2.0 * c * inv_s2);
        *d_phi -= &alpha * v.transpose();
        // ∂/∂φ_ni of ½ρσ⁻² Σ_i μ_i² Σ_n φ_ni² = ρσ⁻² μ_i² φ_ni.
        if self.dropout_ridge > 0.0 {
            for i in 0..m {
                let f = self.dropout_ridge * inv_s2 * mu[i] * mu[i];
                let (col, src) = (d_phi.column_mut(i), phi.column(i));
                for (dst, v) in col.into_iter().zip(src.iter()) {
                    *dst += f * v;
                }
            }
        }
        Some(InputTerms { value, mu })
    }
}

impl ebpilco_api::optim::Objective for BayesianObjective {
    fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        self.evaluate(x, grad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ebpilco_api::testing::check_objective;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn problem(n: usize, m: usize, d: usize, inputs: usize) -> (BayesianObjective, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let z: Vec<f64> = (0..n * d).map(|_| rng.random_range(-1.5..1.5)).collect();
        let targets = (0..inputs)
            .map(|k| {
                (0..n)
                    .map(|r| (z[r * d] * (1.0 + k as f64)).sin() + 0.3 * z[r * d + d - 1])
                    .collect()
            })
            .collect();
        let obj = BayesianObjective {
            z,
            targets,
            basis: m,
            logdet_weight: 1.0,
            min_log_noise: vec![-10.0; inputs],
            mean_precision: vec![0.01; inputs],
            dropout_ridge: 0.0,
        };
        let mut theta: Vec<f64> = (0..d).map(|_| rng.random_range(-0.3..0.3)).collect();
        theta.extend((0..m * d).map(|_| rng.random_range(-1.0..1.0)));
        for _ in 0..inputs {
            theta.extend((0..m).map(|_| rng.random_range(-0.7..0.0)));
            theta.push(-1.5);
        }
        (obj, theta)
    }

    /// The value and `μ*` against a dense `N × N` evaluation of the same formulas,
    /// without and with the dropout ridge.
    #[test]
    fn woodbury_value_and_mean_equal_the_dense_formulas() {
        for ridge in [0.0, 1.0 / 3.0] {
            let (mut obj, theta) = problem(30, 8, 3, 2);
            obj.dropout_ridge = ridge;
            let mut grad = vec![0.0; obj.len()];
            let value = obj.evaluate(&theta, &mut grad);
            let mus = obj.weights(&theta).unwrap();
            let (d, m, n) = (3, 8, 30);
            let phi = design_matrix(&obj.z, &theta[d..d + m * d], &theta[..d]);
            let mut dense = 0.0;
            for k in 0..2 {
                let block = &theta[d + m * d + k * (m + 1)..];
                let s = DMatrix::from_diagonal(&DVector::from_fn(m, |i, _| (2.0 * block[i]).exp()));
                let sigma2 = (2.0 * block[m]).exp();
                let gamma = &phi * s * phi.transpose() + DMatrix::identity(n, n) * sigma2;
                let chol = gamma.clone().cholesky().unwrap();
                let y = DVector::from_column_slice(&obj.targets[k]);
                // Prior and ridge precisions: ε + ρσ⁻²‖φ_i‖².
                let prec = DVector::from_fn(m, |i, _| 0.01 + ridge / sigma2 * phi.column(i).norm_squared());
                let a = phi.transpose() * chol.solve(&phi) + DMatrix::from_diagonal(&prec);
                let mu = a.cholesky().unwrap().solve(&(phi.transpose() * chol.solve(&y)));
                for i in 0..m {
                    assert!(
                        (mu[i] - mus[k][i]).abs() < 1e-8 * (1.0 + mu[i].abs()),
                        "{mu} vs {:?}",
                        mus[k]
                    );
                }
                let e = &y - &phi * &mu;
                let logdet = 2.0 * chol.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
                let penalty: f64 = (0..m).map(|i| prec[i] * mu[i] * mu[i]).sum();
                dense += 0.5 * e.dot(&chol.solve(&e)) + logdet + 0.5 * penalty;
            }
            assert!(
                (value - dense).abs() < 1e-9 * dense.abs(),
                "ridge {ridge}: {value} vs {dense}"
            );
        }
    }

    #[test]
    fn gradient_matches_finite_differences() {
        for (logdet_weight, inputs, ridge) in [(1.0, 1, 0.0), (0.5, 2, 0.0), (1.0, 2, 1.0 / 3.0)] {
            let (mut obj, theta) = problem(40, 10, 3, inputs);
            obj.logdet_weight = logdet_weight;
            obj.dropout_ridge = ridge;
            let err = check_objective(&mut obj, &theta, 1e-6);
            assert!(err < 1e-6);
        }
    }

    #[test]
    fn least_squares_reproduces_a_representable_target() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let z: Vec<f64> = (0..50 * 2).map(|_| rng.random_range(-1.0..1.0)).collect();
        let centres: Vec<f64> = (0..6 * 2).map(|_| rng.random_range(-1.0..1.0)).collect();
        let phi = design_matrix(&z, &centres, &[0.0, -0.2]);
        let w_true = DVector::from_fn(6, |i, _| i as f64 - 2.5);
        let y = &phi * &w_true;
        let w = least_squares_weights(&phi, y.as_slice());
        for i in 0..6 {
            assert!((w[i] - w_true[i]).abs() < 1e-7, "{w:?}");
        }
    }
}
