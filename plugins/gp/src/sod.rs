//! Subset of data: the MC-PILCO reference's greedy rule, computed incrementally.
//!
//! In data order, a point is kept when the latent posterior standard deviation at it,
//! given the points kept so far, exceeds a threshold. The reference refactorises the
//! kept set for every candidate (O(N·M³)); here the Cholesky factor of
//! `K_SS + σ_n² I` grows by one row per kept point, so a candidate costs one
//! triangular solve (O(M²)) and the whole selection O(N·M²). Kernel values and prior
//! variances are those of the full kernel (SE plus any polynomial part).

use serde::{Deserialize, Serialize};

use crate::kernel::SeArd;

/// How the subset-of-data threshold is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SodMode {
    /// `threshold` is a factor of each GP's trained noise std (the reference: 0.5).
    Relative,
    /// `threshold` is a latent standard deviation.
    Absolute,
}

/// Subset-of-data settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sod {
    /// Threshold on the latent posterior std (see `mode`).
    pub threshold: f64,
    /// How to read `threshold`.
    pub mode: SodMode,
}

impl Default for Sod {
    fn default() -> Self {
        Sod {
            threshold: 0.5,
            mode: SodMode::Relative,
        }
    }
}

impl Sod {
    /// The std threshold for a GP with hyperparameters `h`.
    pub fn std_threshold(&self, h: &SeArd) -> f64 {
        match self.mode {
            SodMode::Relative => self.threshold * h.noise_std,
            SodMode::Absolute => self.threshold,
        }
    }
}

/// Indices of the points of `z` (`N × D` row-major) that the greedy rule keeps.
pub fn select(z: &[f64], dim: usize, h: &SeArd, std_threshold: f64) -> Vec<usize> {
    let n = z.len() / dim.max(1);
    if n == 0 {
        return Vec::new();
    }
    let row = |i: usize| &z[i * dim..(i + 1) * dim];
    let noise = h.noise_std * h.noise_std;
    let mut kept = vec![0usize];
    // Lower factor of K_SS + σ² I, row r stored in chol[r] (length r + 1).
    let mut chol: Vec<Vec<f64>> = vec![vec![(h.prior_variance(row(0)) + noise).sqrt()]];
    let mut v = Vec::with_capacity(n);
    for i in 1..n {
        // k(z_i, z_i): λ² for the SE kernel, z-dependent with a polynomial part.
        let prior = h.prior_variance(row(i));
        v.clear();
        for (r, &s) in kept.iter().enumerate() {
            // Forward substitution: v_r = (k_r − Σ_{c<r} L_rc v_c) / L_rr.
            let dot: f64 = chol[r][..r].iter().zip(&v).map(|(a, b)| a * b).sum();
            v.push((h.eval(row(i), row(s)) - dot) / chol[r][r]);
        }
        let vv: f64 = v.iter().map(|x| x * x).sum();
        let latent_var = prior - vv;
        if latent_var.max(0.0).sqrt() > std_threshold {
            let mut new_row = v.clone();
            new_row.push((prior + noise - vv).max(1e-300).sqrt());
            chol.push(new_row);
            kept.push(i);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference's rule written the slow way: a fresh dense solve per candidate.
    fn select_dense(z: &[f64], dim: usize, h: &SeArd, thr: f64) -> Vec<usize> {
        let n = z.len() / dim;
        let row = |i: usize| &z[i * dim..(i + 1) * dim];
        let mut kept = vec![0];
        for i in 1..n {
            let m = kept.len();
            // Solve (K_SS + σ²I) a = k by Gaussian elimination.
            let mut a: Vec<Vec<f64>> = (0..m)
                .map(|r| {
                    let mut line: Vec<f64> = (0..m).map(|c| h.eval(row(kept[r]), row(kept[c]))).collect();
                    line[r] += h.noise_std * h.noise_std;
                    line.push(h.eval(row(kept[r]), row(i)));
                    line
                })
                .collect();
            for c in 0..m {
                for r in c + 1..m {
                    let f = a[r][c] / a[c][c];
                    for k in c..=m {
                        a[r][k] -= f * a[c][k];
                    }
                }
            }
            let mut sol = vec![0.0; m];
            for r in (0..m).rev() {
                sol[r] = (a[r][m] - (r + 1..m).map(|k| a[r][k] * sol[k]).sum::<f64>()) / a[r][r];
            }
            let kk: f64 = (0..m).map(|r| h.eval(row(kept[r]), row(i)) * sol[r]).sum();
            if (h.eval(row(i), row(i)) - kk).max(0.0).sqrt() > thr {
                kept.push(i);
            }
        }
        kept
    }

    #[test]
    fn incremental_selection_equals_the_dense_rule() {
        let dim = 2;
        let z: Vec<f64> = (0..160)
            .map(|i| (((i * 7919) % 101) as f64 / 50.0 - 1.0) * 1.5)
            .collect();
        let h = SeArd {
            lengthscales: vec![0.6, 0.9],
            signal_std: 1.0,
            noise_std: 0.05,
            polynomial: None,
        };
        let with_poly = SeArd {
            polynomial: crate::kernel::Polynomial::reference_initial(dim, 2),
            ..h.clone()
        };
        for thr in [0.01, 0.05, 0.2, 0.5] {
            let fast = select(&z, dim, &with_poly, thr);
            assert_eq!(
                fast,
                select_dense(&z, dim, &with_poly, thr),
                "SE + P(2), threshold {thr}"
            );
        }
        for thr in [0.01, 0.05, 0.2] {
            let fast = select(&z, dim, &h, thr);
            assert_eq!(fast, select_dense(&z, dim, &h, thr), "threshold {thr}");
            assert!(fast[0] == 0 && fast.windows(2).all(|w| w[0] < w[1]));
            if thr == 0.2 {
                assert!(
                    fast.len() < 80,
                    "a coarse threshold keeps only part of 80 points: {}",
                    fast.len()
                );
            }
        }
    }
}
