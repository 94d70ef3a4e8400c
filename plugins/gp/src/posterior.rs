//! The posterior of one scalar GP on a fixed training set, with everything that does
//! not change between predictions cached: `α = Γ⁻¹y`, `Γ⁻¹`, and the training
//! inputs divided by the lengthscales (and, with a polynomial kernel part, the
//! training inputs times each squared polynomial scale).
//!
//! With a polynomial part `k_P` (see [`crate::kernel`]) the cross-covariances are
//! `K* = K*_SE + K*_P`, where `K*_P` costs three `m × D` by `D × N` products (loops
//! here: `D` is a handful), and the prior variance `k(z, z)` depends on the query `z`,
//! so the backward pass differentiates it too. The SE part is computed exactly as
//! without the polynomial part.

use ebpilco_api::Result;
use faer::{Mat, MatMut, MatRef};

use crate::kernel::SeArd;
use crate::linalg;
use ebpilco_api::fastexp::exp_nonpositive;

// The hot loops over particles, compiled for each vector width (ebpilco_api::simd).
ebpilco_api::simd_kernel! {
    fn predict_kernel(p: &Posterior, feat: &[f64], m: usize, s: &mut Scratch) {
        p.predict_impl(feat, m, s)
    }
}
ebpilco_api::simd_kernel! {
    fn backward_kernel(p: &Posterior, g_mean: &[f64], g_var: &[f64], m: usize, s: &mut Scratch, d_feat: &mut [f64]) {
        p.backward_impl(g_mean, g_var, m, s, d_feat)
    }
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
    /// `scaled` transposed (`D × N`): one query's distances run along training points.
    scaled_t: Vec<f64>,
    inv_ls: Vec<f64>,
    alpha: Vec<f64>,
    gamma_inv: Mat<f64>,
    signal_var: f64,
    poly: Option<PolyCache>,
}

/// What predictions need of a polynomial kernel part: the training features times
/// each squared scale (`N × D` row-major) and the squared scales.
#[derive(Debug, Clone)]
struct PolyCache {
    /// `c_d² z_jd`.
    zc: Vec<f64>,
    /// `a_d² z_jd` (empty for degree 1).
    za: Vec<f64>,
    /// `b_d² z_jd` (empty for degree 1).
    zb: Vec<f64>,
    /// `c_d²`.
    c2: Vec<f64>,
    /// `a_d²` (empty for degree 1).
    a2: Vec<f64>,
    /// `b_d²` (empty for degree 1).
    b2: Vec<f64>,
    /// `c_0²`.
    offset2: f64,
}

/// Per-particle buffers of the polynomial part, sized for `cap` particles.
#[derive(Debug, Clone)]
struct PolyScratch {
    /// The raw query features, `D × cap`.
    q: Vec<f64>,
    /// The full `K* = K*_SE + K*_P`, `cap × N` column-major.
    kt: Vec<f64>,
    /// `k_P(q, q)` per particle.
    prior: Vec<f64>,
    /// `Σ_d a_d² q_d²` per particle.
    sa: Vec<f64>,
    /// `Σ_d b_d² q_d²` per particle.
    sb: Vec<f64>,
    /// One column's `k1` (forward) or `∂L/∂K*` (backward).
    lin: Vec<f64>,
    /// One column's first degree-2 factor (forward) or its weight (backward).
    fa: Vec<f64>,
    /// One column's second degree-2 factor (forward) or its weight (backward).
    fb: Vec<f64>,
    /// `∂L/∂features` through `K*_P` being summed, `D × cap`.
    acc: Vec<f64>,
}

/// The sizes of one batched prediction: `m` particles in buffers of `cap`, `n`
/// training points, `d` features.
#[derive(Debug, Clone, Copy)]
struct Shape {
    m: usize,
    cap: usize,
    n: usize,
    d: usize,
}

/// The gradients arriving at one output's latent mean and variance, per particle.
#[derive(Clone, Copy)]
struct Upstream<'a> {
    mean: &'a [f64],
    var: &'a [f64],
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
    /// One query's squared distances to every training point (`N`).
    row: Vec<f64>,
    rs: Vec<f64>,
    acc: Vec<f64>,
    poly: Option<PolyScratch>,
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
            let k = match &hyper.polynomial {
                None => k,
                Some(p) => k + p.eval(&z[i * dim..(i + 1) * dim], &z[j * dim..(j + 1) * dim]),
            };
            if i == j { k + noise_var } else { k }
        });
        let (l, jitter) =
            linalg::cholesky_with_jitter(&gram, &format!("{what}: Cholesky of the Gram matrix"))?;
        let mut alpha = y.clone();
        linalg::solve_cholesky(&l, &mut alpha);
        let gamma_inv = linalg::inverse_from_cholesky(&l);
        let poly = hyper.polynomial.as_ref().map(|p| {
            let sq = |v: &[f64]| v.iter().map(|s| s * s).collect::<Vec<f64>>();
            let (c2, (a2, b2)) = (
                sq(&p.linear),
                p.quadratic
                    .as_ref()
                    .map_or((Vec::new(), Vec::new()), |q| (sq(&q.a), sq(&q.b))),
            );
            let times = |s2: &[f64]| -> Vec<f64> {
                if s2.is_empty() {
                    return Vec::new();
                }
                z.chunks(dim.max(1))
                    .flat_map(|r| r.iter().zip(s2).map(|(v, s)| v * s))
                    .collect()
            };
            PolyCache {
                zc: times(&c2),
                za: times(&a2),
                zb: times(&b2),
                offset2: p.offset * p.offset,
                c2,
                a2,
                b2,
            }
        });
        let scaled_t = (0..dim * n).map(|i| scaled[(i % n) * dim + i / n]).collect();
        Ok(Posterior {
            hyper,
            z,
            y,
            jitter,
            dim,
            scaled,
            scaled_t,
            inv_ls,
            alpha,
            gamma_inv,
            signal_var,
            poly,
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
            row: vec![0.0; n],
            rs: vec![0.0; cap],
            acc: vec![0.0; d * cap],
            poly: self.poly.as_ref().map(|_| PolyScratch {
                q: vec![0.0; d * cap],
                kt: vec![0.0; cap * n],
                prior: vec![0.0; cap],
                sa: vec![0.0; cap],
                sb: vec![0.0; cap],
                lin: vec![0.0; cap],
                fa: vec![0.0; cap],
                fb: vec![0.0; cap],
                acc: vec![0.0; d * cap],
            }),
        }
    }

    /// Latent mean and variance at the `m` query features `feat` (`D × cap`); results
    /// in `s.mean[..m]` and via [`Self::variance`].
    pub fn predict(&self, feat: &[f64], m: usize, s: &mut Scratch) {
        predict_kernel(self, feat, m, s)
    }

    #[inline(always)]
    fn predict_impl(&self, feat: &[f64], m: usize, s: &mut Scratch) {
        let (n, d, cap) = (self.len(), self.dim, s.cap);
        for k in 0..d {
            for p in 0..m {
                s.zq[k * cap + p] = feat[k * cap + p] * self.inv_ls[k];
            }
        }
        if m == 1 {
            self.cross_covariances_one(s);
        } else {
            self.cross_covariances(m, s);
        }
        // With a polynomial part, K* is the sum in `kt` and `s.k` keeps the SE part.
        if let (Some(pc), Some(ps)) = (&self.poly, &mut s.poly) {
            pc.forward(feat, Shape { m, cap, n, d }, &s.k, ps);
        }
        let k_total: &[f64] = match (&self.poly, &s.poly) {
            (Some(_), Some(ps)) => &ps.kt,
            _ => &s.k,
        };
        let k_view = MatRef::from_column_major_slice_with_stride(k_total, m, n, cap);
        let a_view = MatMut::from_column_major_slice_with_stride_mut(&mut s.a, m, n, cap);
        linalg::matmul(a_view, k_view, self.gamma_inv.as_ref());
        let (mean, var) = (&mut s.mean[..m], &mut s.raw_var[..m]);
        mean.fill(0.0);
        var.fill(self.signal_var);
        if let (Some(_), Some(ps)) = (&self.poly, &s.poly) {
            for (v, &pv) in var.iter_mut().zip(&ps.prior[..m]) {
                *v += pv;
            }
        }
        for j in 0..n {
            let (kc, ac, alpha) = (
                &k_total[j * cap..j * cap + m],
                &s.a[j * cap..j * cap + m],
                self.alpha[j],
            );
            for p in 0..m {
                mean[p] += kc[p] * alpha;
                var[p] -= kc[p] * ac[p];
            }
        }
    }

    /// `K*` for the `m` scaled queries in `s.zq`: column `j` holds `k(query_p, z_j)`
    /// for every particle `p` (contiguous in `p`).
    #[inline(always)]
    fn cross_covariances(&self, m: usize, s: &mut Scratch) {
        let (n, d, cap) = (self.len(), self.dim, s.cap);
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
    }

    /// [`Self::cross_covariances`] for one query (iLQR's linearisations and rollouts):
    /// the same operations per `K*_j`, vectorised along the training points instead of
    /// the particles, so the result is the same to the bit.
    #[inline(always)]
    fn cross_covariances_one(&self, s: &mut Scratch) {
        let (n, d, cap) = (self.len(), self.dim, s.cap);
        let d2 = &mut s.row[..n];
        d2.fill(0.0);
        for k in 0..d {
            let (qv, zk) = (s.zq[k * cap], &self.scaled_t[k * n..(k + 1) * n]);
            for (acc, &c) in d2.iter_mut().zip(zk) {
                let diff = qv - c;
                *acc += diff * diff;
            }
        }
        for (j, &dv) in d2.iter().enumerate() {
            s.k[j * cap] = self.signal_var * exp_nonpositive(-dv);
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
        backward_kernel(self, g_mean, g_var, m, s, d_feat)
    }

    #[inline(always)]
    fn backward_impl(&self, g_mean: &[f64], g_var: &[f64], m: usize, s: &mut Scratch, d_feat: &mut [f64]) {
        let (n, d, cap) = (self.len(), self.dim, s.cap);
        // A clamped variance does not depend on the inputs.
        for p in 0..m {
            s.w[p] = if s.raw_var[p] > 0.0 { g_var[p] } else { 0.0 };
        }
        s.rs[..m].fill(0.0);
        s.acc[..d * cap].fill(0.0);
        if m == 1 {
            self.backward_sums_one(g_mean, s);
        } else {
            self.backward_sums(g_mean, m, s);
        }
        for k in 0..d {
            let scale = -2.0 * self.inv_ls[k];
            for p in 0..m {
                d_feat[k * cap + p] += scale * (s.zq[k * cap + p] * s.rs[p] - s.acc[k * cap + p]);
            }
        }
        if let (Some(pc), Some(ps)) = (&self.poly, &mut s.poly) {
            let upstream = Upstream {
                mean: g_mean,
                var: &s.w[..m],
            };
            let shape = Shape { m, cap, n, d };
            pc.backward(upstream, &self.alpha, &s.a, shape, ps, d_feat);
        }
    }
    /// The sums of the backward pass over training points, into `s.rs` (`Σ_j w_pj`)
    /// and `s.acc` (`Σ_j w_pj z_jk`), with `w_pj = ∂L/∂K*_pj · K*_pj` and
    /// `∂L/∂K*_pj = g_mean_p α_j − 2 g_var_p (K*Γ⁻¹)_pj` (`g_var` in `s.w`); `s.rs` and
    /// `s.acc` start at zero.
    #[inline(always)]
    fn backward_sums(&self, g_mean: &[f64], m: usize, s: &mut Scratch) {
        let (n, d, cap) = (self.len(), self.dim, s.cap);
        let (gv, rs, acc) = (&s.w[..m], &mut s.rs[..m], &mut s.acc);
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
    }

    /// [`Self::backward_sums`] for one query: the same sums in the same
    /// (training-point) order, without the particle blocks around them.
    #[inline(always)]
    fn backward_sums_one(&self, g_mean: &[f64], s: &mut Scratch) {
        let (n, d, cap) = (self.len(), self.dim, s.cap);
        let (gm, g) = (g_mean[0], s.w[0]);
        let mut r = s.rs[0];
        for j in 0..n {
            let w = (gm * self.alpha[j] - 2.0 * g * s.a[j * cap]) * s.k[j * cap];
            r += w;
            let zj = &self.scaled[j * d..(j + 1) * d];
            for (k, &c) in zj.iter().enumerate() {
                s.acc[k * cap] += w * c;
            }
        }
        s.rs[0] = r;
    }
}

impl PolyCache {
    /// `Σ_d s_d q_dp z_jd` for every particle `p` into `out` (`zs` = training rows
    /// times squared scales), starting from `init`.
    #[inline(always)]
    fn column(q: &[f64], zs_row: &[f64], m: usize, cap: usize, init: f64, out: &mut [f64]) {
        let out = &mut out[..m];
        out.fill(init);
        for (k, &c) in zs_row.iter().enumerate() {
            for (o, &qv) in out.iter_mut().zip(&q[k * cap..k * cap + m]) {
                *o += qv * c;
            }
        }
    }

    /// `ps.kt = kse + K*_P` and the polynomial prior variances for the `m` query
    /// features `feat` (`D × cap`).
    #[inline(always)]
    fn forward(&self, feat: &[f64], shape: Shape, kse: &[f64], ps: &mut PolyScratch) {
        let Shape { m, cap, n, d } = shape;
        for k in 0..d {
            ps.q[k * cap..k * cap + m].copy_from_slice(&feat[k * cap..k * cap + m]);
        }
        let quad = !self.a2.is_empty();
        let (prior, sa, sb) = (&mut ps.prior[..m], &mut ps.sa[..m], &mut ps.sb[..m]);
        prior.fill(self.offset2);
        sa.fill(0.0);
        sb.fill(0.0);
        for k in 0..d {
            let q = &ps.q[k * cap..k * cap + m];
            let c2 = self.c2[k];
            for (pr, &qv) in prior.iter_mut().zip(q) {
                *pr += c2 * qv * qv;
            }
            if quad {
                let (a2, b2) = (self.a2[k], self.b2[k]);
                for p in 0..m {
                    let q2 = q[p] * q[p];
                    sa[p] += a2 * q2;
                    sb[p] += b2 * q2;
                }
            }
        }
        if quad {
            for p in 0..m {
                prior[p] += sa[p] * sb[p];
            }
        }
        for j in 0..n {
            let row = j * d..(j + 1) * d;
            Self::column(&ps.q, &self.zc[row.clone()], m, cap, self.offset2, &mut ps.lin);
            let col = &mut ps.kt[j * cap..j * cap + m];
            let (ks, lin) = (&kse[j * cap..j * cap + m], &ps.lin[..m]);
            if quad {
                Self::column(&ps.q, &self.za[row.clone()], m, cap, 0.0, &mut ps.fa);
                Self::column(&ps.q, &self.zb[row], m, cap, 0.0, &mut ps.fb);
                let (fa, fb) = (&ps.fa[..m], &ps.fb[..m]);
                for p in 0..m {
                    col[p] = ks[p] + lin[p] + fa[p] * fb[p];
                }
            } else {
                for p in 0..m {
                    col[p] = ks[p] + lin[p];
                }
            }
        }
    }

    /// Adds the polynomial part's `∂L/∂features` into `d_feat`: through `K*_P` with
    /// `∂L/∂K*_pj = g_mean_p α_j − 2 g_var_p (K*Γ⁻¹)_pj`, and through the prior
    /// variance (`kg` is `K*Γ⁻¹`, `cap × N` column-major).
    #[inline(always)]
    fn backward(
        &self,
        upstream: Upstream,
        alpha: &[f64],
        kg: &[f64],
        shape: Shape,
        ps: &mut PolyScratch,
        d_feat: &mut [f64],
    ) {
        let Shape { m, cap, d, .. } = shape;
        let Upstream {
            mean: g_mean,
            var: g_var,
        } = upstream;
        let quad = !self.a2.is_empty();
        let acc = &mut ps.acc;
        acc[..d * cap].fill(0.0);
        for (j, &alpha_j) in alpha.iter().enumerate() {
            let row = j * d..(j + 1) * d;
            if quad {
                Self::column(&ps.q, &self.za[row.clone()], m, cap, 0.0, &mut ps.fa);
                Self::column(&ps.q, &self.zb[row.clone()], m, cap, 0.0, &mut ps.fb);
            }
            let ac = &kg[j * cap..j * cap + m];
            let (w, fa, fb) = (&mut ps.lin[..m], &mut ps.fa[..m], &mut ps.fb[..m]);
            for p in 0..m {
                w[p] = g_mean[p] * alpha_j - 2.0 * g_var[p] * ac[p];
            }
            if quad {
                // ∂k2/∂q = a² z · (b-factor) + b² z · (a-factor): the weights swap.
                for p in 0..m {
                    let (x, y) = (fa[p], fb[p]);
                    fa[p] = w[p] * y;
                    fb[p] = w[p] * x;
                }
            }
            for k in 0..d {
                let out = &mut acc[k * cap..k * cap + m];
                let c = self.zc[j * d + k];
                if quad {
                    let (za, zb) = (self.za[j * d + k], self.zb[j * d + k]);
                    for p in 0..m {
                        out[p] += w[p] * c + fa[p] * za + fb[p] * zb;
                    }
                } else {
                    for p in 0..m {
                        out[p] += w[p] * c;
                    }
                }
            }
        }
        // The prior variance: ∂/∂q_k = 2 q_k (c_k² + a_k² Σb²q² + b_k² Σa²q²).
        for k in 0..d {
            let (q, out, a) = (
                &ps.q[k * cap..k * cap + m],
                &mut d_feat[k * cap..k * cap + m],
                &acc[k * cap..k * cap + m],
            );
            let c2 = self.c2[k];
            if quad {
                let (a2, b2) = (self.a2[k], self.b2[k]);
                for p in 0..m {
                    out[p] += a[p] + 2.0 * g_var[p] * q[p] * (c2 + a2 * ps.sb[p] + b2 * ps.sa[p]);
                }
            } else {
                for p in 0..m {
                    out[p] += a[p] + 2.0 * g_var[p] * q[p] * c2;
                }
            }
        }
    }
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ebpilco_api::simd::{self, SimdLevel};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// One query's path (iLQR's) computes `K*` and the backward sums with the same
    /// operations as the particle-batched path: bit for bit, at every vector width,
    /// for training-set sizes below, at and above a vector's length, in buffers of one
    /// row and of several.
    #[test]
    fn the_one_query_path_equals_the_batched_loops_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for (n, d, cap) in [(1, 2, 1), (7, 3, 1), (8, 5, 1), (61, 6, 1), (37, 4, 3)] {
            let z: Vec<f64> = (0..n * d).map(|_| rng.random_range(-2.0..2.0)).collect();
            let y: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let hyper = SeArd {
                lengthscales: (0..d).map(|_| rng.random_range(0.5..2.0)).collect(),
                signal_std: 1.3,
                noise_std: 0.1,
                polynomial: None,
            };
            let post = Posterior::new(hyper, z, y, "test").expect("well posed");
            let feat: Vec<f64> = (0..d * cap).map(|_| rng.random_range(-2.0..2.0)).collect();
            let (g_mean, g_var) = ([0.7, 0.0, 0.0], [-0.4, 0.0, 0.0]);
            for level in SimdLevel::ALL.into_iter().filter(|&l| l <= simd::detected()) {
                simd::set_max_level(level);
                let mut s = post.scratch(cap);
                post.predict(&feat, 1, &mut s);
                let mut d_feat = vec![0.0; d * cap];
                post.backward(&g_mean, &g_var, 1, &mut s, &mut d_feat);

                let mut r = post.scratch(cap);
                r.zq.clone_from(&s.zq);
                post.cross_covariances(1, &mut r);
                assert_eq!(bits(&s.k), bits(&r.k), "K*, n {n}, d {d}, cap {cap} at {level}");
                r.a.clone_from(&s.a);
                r.w[0] = if s.raw_var[0] > 0.0 { g_var[0] } else { 0.0 };
                post.backward_sums(&g_mean, 1, &mut r);
                assert_eq!(bits(&s.rs[..1]), bits(&r.rs[..1]), "Σ w at {level}");
                assert_eq!(bits(&s.acc), bits(&r.acc), "Σ w z at {level}");
            }
            simd::set_max_level(SimdLevel::Avx512);
        }
    }
}
