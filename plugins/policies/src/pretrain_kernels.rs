//! The two dense kernels of one [`crate::pretrain::BayesianObjective`] evaluation that
//! dominated it: the Gram matrix `ΦᵀΦ` (`N × M` by `M`) and the inverse of the `M × M`
//! Cholesky factorisation of `B̃`.
//!
//! Both give **bit for bit** what nalgebra's `phi.tr_mul(&phi)` and
//! `Cholesky::inverse` give (the pretrained policies, and so every result downstream,
//! do not change), only faster:
//!
//! - each Gram entry is nalgebra's dot product — eight strided partial sums combined
//!   in the same order — with the eight partial sums held in one vector register and
//!   four entries computed per pass over a column; the matrix is symmetric bit for bit
//!   (`a_k b_k = b_k a_k` and the order is the same), so only `j ≥ i` is computed;
//! - the inverse solves `L Lᴴ X = I` column by column exactly as nalgebra does (forward
//!   substitution by `axpy`, back substitution by dot products), eight columns at a
//!   time in vector lanes; the forward substitution of column `j` starts at row `j`,
//!   because the rows above it are `+0` and stay `+0` in nalgebra's as well.
//!
//! Compiled per vector width (`ebpilco_api::simd`); the tests compare every level with
//! nalgebra.

use nalgebra::DMatrix;

/// Columns of the Gram matrix computed per pass over a column of `Φ`.
const GRAM_BLOCK: usize = 4;
/// Right-hand sides of the inverse solved together (one per vector lane).
const RHS_LANES: usize = 8;

/// `ΦᵀΦ`, bit-identical to nalgebra's `phi.tr_mul(phi)`.
///
/// ```
/// use nalgebra::DMatrix;
/// let phi = DMatrix::from_fn(13, 3, |r, c| (r as f64 * 0.3 - c as f64).exp());
/// assert_eq!(ebpilco_policies::pretrain_kernels::gram(&phi), phi.tr_mul(&phi));
/// ```
pub fn gram(phi: &DMatrix<f64>) -> DMatrix<f64> {
    let (n, m) = phi.shape();
    let mut out = DMatrix::<f64>::zeros(m, m);
    gram_kernel(phi.as_slice(), n, m, out.as_mut_slice());
    out
}

ebpilco_api::simd_kernel! {
    /// Fills `out` (`m × m`, column-major) with the dot products of the columns of
    /// `phi` (`n × m`, column-major).
    fn gram_kernel(phi: &[f64], n: usize, m: usize, out: &mut [f64]) {
        gram_impl(phi, n, m, out)
    }
}

#[inline(always)]
fn gram_impl(phi: &[f64], n: usize, m: usize, out: &mut [f64]) {
    let col = |i: usize| &phi[i * n..(i + 1) * n];
    // Without wide registers four entries' 32 partial sums spill: one entry per pass.
    let block = if ebpilco_api::simd::active() == ebpilco_api::simd::SimdLevel::Scalar {
        1
    } else {
        GRAM_BLOCK
    };
    for i in 0..m {
        let a = col(i);
        let mut j = i;
        while j < m {
            let width = block.min(m - j);
            let mut dots = [0.0; GRAM_BLOCK];
            if width == GRAM_BLOCK {
                dots = dot_block(a, std::array::from_fn(|c| col(j + c)));
            } else {
                for (c, d) in dots.iter_mut().enumerate().take(width) {
                    *d = dot_block(a, [col(j + c)])[0];
                }
            }
            for (c, &d) in dots.iter().enumerate().take(width) {
                out[(j + c) * m + i] = d;
                out[i * m + j + c] = d;
            }
            j += width;
        }
    }
}

/// nalgebra's dot product of `a` with each of `bs`: partial sums `s_l` over the
/// elements `8t + l` of the whole blocks of eight, then
/// [`combine_partial_sums`], and the remaining
/// elements added one by one.
#[inline(always)]
fn dot_block<const B: usize>(a: &[f64], bs: [&[f64]; B]) -> [f64; B] {
    let n = a.len();
    let whole = n / 8 * 8;
    let mut acc = [[0.0f64; 8]; B];
    let mut t = 0;
    while t < whole {
        let a8: &[f64; 8] = a[t..t + 8].try_into().expect("eight elements");
        for (acc, b) in acc.iter_mut().zip(bs.iter()) {
            let b8: &[f64; 8] = b[t..t + 8].try_into().expect("eight elements");
            for l in 0..8 {
                acc[l] += a8[l] * b8[l];
            }
        }
        t += 8;
    }
    std::array::from_fn(|c| {
        let mut res = combine_partial_sums(&acc[c]);
        for k in whole..n {
            res += a[k] * bs[c][k];
        }
        res
    })
}

/// nalgebra's combination of a dot product's eight partial sums `s_l`:
/// `(((0 + (s0 + s4)) + (s1 + s5)) + (s2 + s6)) + (s3 + s7)`.
#[inline(always)]
fn combine_partial_sums(s: &[f64; 8]) -> f64 {
    let mut res = 0.0;
    res += s[0] + s[4];
    res += s[1] + s[5];
    res += s[2] + s[6];
    res += s[3] + s[7];
    res
}

/// `(L Lᴴ)⁻¹` from the lower triangle of `l` (the factor as nalgebra's
/// `Cholesky::l_dirty` holds it), bit-identical to `Cholesky::inverse`.
///
/// ```
/// use nalgebra::DMatrix;
/// let b = DMatrix::from_fn(11, 11, |i, j| if i == j { 2.0 } else { 0.1 / (1.0 + (i + j) as f64) });
/// let chol = b.cholesky().unwrap();
/// let inv = ebpilco_policies::pretrain_kernels::cholesky_inverse(chol.l_dirty());
/// assert_eq!(inv, chol.inverse());
/// ```
pub fn cholesky_inverse(l: &DMatrix<f64>) -> DMatrix<f64> {
    let m = l.nrows();
    let mut out = DMatrix::<f64>::zeros(m, m);
    inverse_kernel(l.as_slice(), m, out.as_mut_slice());
    out
}

ebpilco_api::simd_kernel! {
    /// Fills `out` (`m × m`, column-major) with the inverse of `L Lᴴ`, `L` the lower
    /// triangle of `l` (`m × m`, column-major).
    fn inverse_kernel(l: &[f64], m: usize, out: &mut [f64]) {
        inverse_impl(l, m, out)
    }
}

#[inline(always)]
fn inverse_impl(l: &[f64], m: usize, out: &mut [f64]) {
    // Eight right-hand sides, row-major: row r holds element r of each.
    let mut x = vec![[0.0f64; RHS_LANES]; m];
    for j0 in (0..m).step_by(RHS_LANES) {
        for (r, row) in x.iter_mut().enumerate() {
            *row = std::array::from_fn(|c| if r == j0 + c { 1.0 } else { 0.0 });
        }
        // L y = e_j: for each row i, y_i = b_i / L_ii, then b_{i+1..} += (−y_i) L_{i+1.., i}.
        for i in j0..m {
            let col = &l[i * m..(i + 1) * m];
            let diag = col[i];
            let coeff: [f64; RHS_LANES] = std::array::from_fn(|c| x[i][c] / diag);
            x[i] = coeff;
            let neg: [f64; RHS_LANES] = std::array::from_fn(|c| -coeff[c]);
            for (row, &lv) in x[i + 1..].iter_mut().zip(&col[i + 1..]) {
                for c in 0..RHS_LANES {
                    row[c] += neg[c] * lv; // nalgebra: `(−y_i · L) · 1 + 1 · b`, the same sum
                }
            }
        }
        // Lᴴ x = y: for i from the last row up, x_i = (y_i − L_{i+1.., i} · x_{i+1..}) / L_ii.
        for i in (0..m).rev() {
            let col = &l[i * m..(i + 1) * m];
            let dot = dot_lanes(&col[i + 1..], &x[i + 1..]);
            for c in 0..RHS_LANES {
                x[i][c] = (x[i][c] - dot[c]) / col[i];
            }
        }
        for c in 0..RHS_LANES.min(m - j0) {
            let dst = &mut out[(j0 + c) * m..(j0 + c + 1) * m];
            for (d, row) in dst.iter_mut().zip(&x) {
                *d = row[c];
            }
        }
    }
}

/// [`dot_block`]'s order for `a · x_c` in every lane `c`, `x` row-major.
#[inline(always)]
fn dot_lanes(a: &[f64], x: &[[f64; RHS_LANES]]) -> [f64; RHS_LANES] {
    let n = a.len();
    let whole = n / 8 * 8;
    let mut acc = [[0.0f64; RHS_LANES]; 8];
    let mut t = 0;
    while t < whole {
        for l in 0..8 {
            let (av, row) = (a[t + l], &x[t + l]);
            for c in 0..RHS_LANES {
                acc[l][c] += av * row[c];
            }
        }
        t += 8;
    }
    std::array::from_fn(|c| {
        let mut res = combine_partial_sums(&std::array::from_fn(|l| acc[l][c]));
        for k in whole..n {
            res += a[k] * x[k][c];
        }
        res
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ebpilco_api::simd::{self, SimdLevel};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn bits(m: &DMatrix<f64>) -> Vec<u64> {
        m.iter().map(|v| v.to_bits()).collect()
    }

    /// Every shape class: fewer than eight rows, whole blocks only, a tail; column
    /// counts that do and do not fill the last block of four and of eight lanes.
    #[test]
    fn gram_and_inverse_equal_nalgebra_bit_for_bit_at_every_level() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (n, m) in [(5, 3), (16, 8), (37, 9), (600, 200), (61, 17), (1, 1)] {
            let phi = DMatrix::from_fn(n, m, |_, _| {
                let v: f64 = rng.random_range(-1.0..1.0);
                // Exact zeros, as far-away basis functions give.
                if v.abs() < 0.1 { 0.0 } else { v.exp() }
            });
            let want_gram = phi.tr_mul(&phi);
            let b = DMatrix::from_fn(m, m, |i, j| {
                want_gram[(i, j)] * 0.3 + if i == j { 1.0 } else { 0.0 }
            });
            let chol = b.cholesky().expect("positive definite");
            let want_inv = chol.inverse();
            for level in SimdLevel::ALL.into_iter().filter(|&l| l <= simd::detected()) {
                simd::set_max_level(level);
                assert_eq!(bits(&gram(&phi)), bits(&want_gram), "gram {n}×{m} at {level}");
                assert_eq!(
                    bits(&cholesky_inverse(chol.l_dirty())),
                    bits(&want_inv),
                    "inverse {m}×{m} at {level}"
                );
            }
            simd::set_max_level(SimdLevel::Avx512);
        }
    }
}
