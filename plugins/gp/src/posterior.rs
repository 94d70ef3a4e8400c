//! The posterior of one scalar GP on a fixed training set, with everything that does
//! not change between predictions cached: `α = Γ⁻¹y`, `Γ⁻¹`, and the training
//! inputs divided by the lengthscales.

use ebpilco_api::Result;
use faer::{Mat, MatMut, MatRef};

use crate::kernel::SeArd;
use crate::linalg;
use ebpilco_api::fastexp::exp_nonpositive;

/// Whether the AVX2+FMA versions of the hot loops can run on this CPU.
#[inline]
fn wide_simd() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

// The hot loops compiled a second time with AVX2+FMA, chosen at run time so the
// binary stays portable; the loops over particles then vectorise four lanes wide.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn predict_wide(p: &Posterior, feat: &[f64], m: usize, s: &mut Scratch) {
    p.predict_impl(feat, m, s)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn backward_wide(
    p: &Posterior,
    g_mean: &[f64],
    g_var: &[f64],
    m: usize,
    s: &mut Scratch,
    d_feat: &mut [f64],
) {
    p.backward_impl(g_mean, g_var, m, s, d_feat)
}

/// One output's GP posterior.
#[derive(Debug, Clone)]
pub struct Posterior {
    /// Hyperparameters.
    pub hyper: SeArd,
    /// Training features, `N × D` row-major (what is serialised).
    pub z: Vec<f64>,
    /// Training targets.
    pub y: Vec<f64>,
    /// Jitter that the Cholesky of `Γ` needed (0 for a well-posed problem).
    pub jitter: f64,
    dim: usize,
    scaled: Vec<f64>,
    inv_ls: Vec<f64>,
    alpha: Vec<f64>,
    gamma_inv: Mat<f64>,
    signal_var: f64,
}

/// Per-output buffers of one batched prediction, sized for `cap` particles.
#[derive(Debug, Clone)]
pub struct Scratch {
    cap: usize,
    /// Query features over the lengthscales, `D × cap`.
    zq: Vec<f64>,
    /// `K*`, `cap × N` column-major.
    k: Vec<f64>,
    /// `K* Γ⁻¹`, `cap × N` column-major.
    a: Vec<f64>,
    /// Latent mean per particle.
    pub mean: Vec<f64>,
    /// Latent variance per particle before clamping at 0.
    raw_var: Vec<f64>,
    w: Vec<f64>,
    rs: Vec<f64>,
    acc: Vec<f64>,
}

impl Posterior {
    /// Factorises `Γ = K + σ_n² I` (with jitter if needed) and caches the posterior.
    /// `z` is `N × D` row-major. `what` names the output in errors.
    pub fn new(hyper: SeArd, z: Vec<f64>, y: Vec<f64>, what: &str) -> Result<Self> {
        let dim = hyper.lengthscales.len();
        let n = y.len();
        let inv_ls: Vec<f64> = hyper.lengthscales.iter().map(|l| 1.0 / l).collect();
        let scaled: Vec<f64> = z
            .chunks(dim.max(1))
            .flat_map(|r| r.iter().zip(&inv_ls).map(|(v, s)| v * s))
            .collect();
        let signal_var = hyper.signal_std * hyper.signal_std;
        let noise_var = hyper.noise_std * hyper.noise_std;
        let gram = Mat::from_fn(n, n, |i, j| {
            let k = signal_var
                * (-sq_dist(&scaled[i * dim..(i + 1) * dim], &scaled[j * dim..(j + 1) * dim])).exp();
            if i == j { k + noise_var } else { k }
        });
        let (l, jitter) =
            linalg::cholesky_with_jitter(&gram, &format!("{what}: Cholesky of the Gram matrix"))?;
        let mut alpha = y.clone();
        linalg::solve_cholesky(&l, &mut alpha);
        let gamma_inv = linalg::inverse_from_cholesky(&l);
        Ok(Posterior {
            hyper,
            z,
            y,
            jitter,
            dim,
            scaled,
            inv_ls,
            alpha,
            gamma_inv,
            signal_var,
        })
    }

    /// Number of training points.
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// Whether there are no training points.
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Buffers for batches of up to `cap` particles.
    pub fn scratch(&self, cap: usize) -> Scratch {
        let (n, d) = (self.len(), self.dim);
        Scratch {
            cap,
            zq: vec![0.0; d * cap],
            k: vec![0.0; cap * n],
            a: vec![0.0; cap * n],
            mean: vec![0.0; cap],
            raw_var: vec![0.0; cap],
            w: vec![0.0; cap],
            rs: vec![0.0; cap],
            acc: vec![0.0; d * cap],
        }
    }

    /// Latent mean and variance at the `m` query features `feat` (`D × cap`); results
    /// in `s.mean[..m]` and via [`Self::variance`].
    pub fn predict(&self, feat: &[f64], m: usize, s: &mut Scratch) {
        #[cfg(target_arch = "x86_64")]
        if wide_simd() {
            // SAFETY: the CPU has the features `predict_wide` is compiled for.
            return unsafe { predict_wide(self, feat, m, s) };
        }
        self.predict_impl(feat, m, s)
    }

    #[inline(always)]
    fn predict_impl(&self, feat: &[f64], m: usize, s: &mut Scratch) {
        let (n, d, cap) = (self.len(), self.dim, s.cap);
        for k in 0..d {
            for p in 0..m {
                s.zq[k * cap + p] = feat[k * cap + p] * self.inv_ls[k];
            }
        }
        // K*: column j holds k(query_p, z_j) for every particle p (contiguous in p).
        for j in 0..n {
            let zj = &self.scaled[j * d..(j + 1) * d];
            let d2 = &mut s.w[..m];
            d2.fill(0.0);
            for k in 0..d {
                let (q, c) = (&s.zq[k * cap..k * cap + m], zj[k]);
                for (acc, &qv) in d2.iter_mut().zip(q) {
                    let diff = qv - c;
                    *acc += diff * diff;
                }
            }
            let col = &mut s.k[j * cap..j * cap + m];
            for (kv, &dv) in col.iter_mut().zip(d2.iter()) {
                *kv = self.signal_var * exp_nonpositive(-dv);
            }
        }
        let k_view = MatRef::from_column_major_slice_with_stride(&s.k, m, n, cap);
        let a_view = MatMut::from_column_major_slice_with_stride_mut(&mut s.a, m, n, cap);
        linalg::matmul(a_view, k_view, self.gamma_inv.as_ref());
        let (mean, var) = (&mut s.mean[..m], &mut s.raw_var[..m]);
        mean.fill(0.0);
        var.fill(self.signal_var);
        for j in 0..n {
            let (kc, ac, alpha) = (
                &s.k[j * cap..j * cap + m],
                &s.a[j * cap..j * cap + m],
                self.alpha[j],
            );
            for p in 0..m {
                mean[p] += kc[p] * alpha;
                var[p] -= kc[p] * ac[p];
            }
        }
    }

    /// The latent variance of particle `p` of the last prediction, clamped at 0
    /// (round-off can make it slightly negative at training inputs).
    pub fn variance(&self, s: &Scratch, p: usize) -> f64 {
        s.raw_var[p].max(0.0)
    }

    /// Reverse mode of [`Self::predict`]: given `∂L/∂mean` and `∂L/∂var` per particle,
    /// adds `∂L/∂features` into `d_feat` (`D × cap`).
    pub fn backward(&self, g_mean: &[f64], g_var: &[f64], m: usize, s: &mut Scratch, d_feat: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if wide_simd() {
            // SAFETY: the CPU has the features `backward_wide` is compiled for.
            return unsafe { backward_wide(self, g_mean, g_var, m, s, d_feat) };
        }
        self.backward_impl(g_mean, g_var, m, s, d_feat)
    }

    #[inline(always)]
    fn backward_impl(&self, g_mean: &[f64], g_var: &[f64], m: usize, s: &mut Scratch, d_feat: &mut [f64]) {
        let (n, d, cap) = (self.len(), self.dim, s.cap);
        // A clamped variance does not depend on the inputs.
        for p in 0..m {
            s.w[p] = if s.raw_var[p] > 0.0 { g_var[p] } else { 0.0 };
        }
        let (gv, rs, acc) = (&s.w[..m], &mut s.rs[..m], &mut s.acc);
        rs.fill(0.0);
        acc[..d * cap].fill(0.0);
        // ∂L/∂K*_pj = g_mean_p α_j − 2 g_var_p (K*Γ⁻¹)_pj; times K*_pj it is the weight
        // of (q_p − z_j) in the derivative of the exponent.
        let mut col = [0.0f64; 64];
        for j in 0..n {
            let (kc, ac, alpha) = (
                &s.k[j * cap..j * cap + m],
                &s.a[j * cap..j * cap + m],
                self.alpha[j],
            );
            let zj = &self.scaled[j * d..(j + 1) * d];
            for start in (0..m).step_by(64) {
                let end = (start + 64).min(m);
                for p in start..end {
                    let w = (g_mean[p] * alpha - 2.0 * gv[p] * ac[p]) * kc[p];
                    col[p - start] = w;
                    rs[p] += w;
                }
                for k in 0..d {
                    let c = zj[k];
                    let row = &mut acc[k * cap + start..k * cap + end];
                    for (a, &w) in row.iter_mut().zip(&col[..end - start]) {
                        *a += w * c;
                    }
                }
            }
        }
        for k in 0..d {
            let scale = -2.0 * self.inv_ls[k];
            for p in 0..m {
                d_feat[k * cap + p] += scale * (s.zq[k * cap + p] * rs[p] - acc[k * cap + p]);
            }
        }
    }
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}
