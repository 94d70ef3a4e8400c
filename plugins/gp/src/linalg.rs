//! Dense kernels on faer with explicit sequential parallelism: the GP code decides
//! where threads go (over particle blocks), never a global setting.

use ebpilco_api::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{Accum, Mat, MatMut, MatRef, Par};

/// `dst = a · b` (dst overwritten), single-threaded faer GEMM.
pub fn matmul(dst: MatMut<'_, f64>, a: MatRef<'_, f64>, b: MatRef<'_, f64>) {
    faer::linalg::matmul::matmul(dst, Accum::Replace, a, b, 1.0, Par::Seq);
}

/// The lower Cholesky factor of the symmetric positive definite `a` (only its lower
/// triangle is read), or `None` if a pivot is not positive.
pub fn cholesky(a: &Mat<f64>) -> Option<Mat<f64>> {
    let n = a.nrows();
    let mut l = a.clone();
    let mut buf = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(
        n,
        Par::Seq,
        Default::default(),
    ));
    let stack = MemStack::new(&mut buf);
    llt::factor::cholesky_in_place(
        l.as_mut(),
        Default::default(),
        Par::Seq,
        stack,
        Default::default(),
    )
    .ok()?;
    for j in 0..n {
        for i in 0..j {
            l[(i, j)] = 0.0;
        }
    }
    Some(l)
}

/// Cholesky of `a + jitter·I`, with `jitter` 0 first and then growing tenfold from
/// 1e-10 of the mean diagonal up to 1e-4 of it; returns the factor and the jitter
/// used, or a typed error naming `what`.
pub fn cholesky_with_jitter(a: &Mat<f64>, what: &str) -> Result<(Mat<f64>, f64)> {
    let n = a.nrows();
    let mean_diag = (0..n).map(|i| a[(i, i)]).sum::<f64>() / n.max(1) as f64;
    if !mean_diag.is_finite() || mean_diag <= 0.0 {
        return Err(Error::Numerical {
            what: what.into(),
            reason: format!("the matrix diagonal is not positive and finite (mean {mean_diag})"),
        });
    }
    let mut jitter = 0.0;
    loop {
        let mut shifted = a.clone();
        for i in 0..n {
            shifted[(i, i)] += jitter;
        }
        if let Some(l) = cholesky(&shifted) {
            return Ok((l, jitter));
        }
        jitter = if jitter == 0.0 {
            1e-10 * mean_diag
        } else {
            jitter * 10.0
        };
        if jitter > 1e-4 * mean_diag {
            return Err(Error::Numerical {
                what: what.into(),
                reason: format!("not positive definite even with jitter {:.1e}", jitter / 10.0),
            });
        }
    }
}

/// `(L Lᵀ)⁻¹` from the lower factor `l`, both triangles filled.
pub fn inverse_from_cholesky(l: &Mat<f64>) -> Mat<f64> {
    let n = l.nrows();
    let mut out = Mat::zeros(n, n);
    let mut buf = MemBuffer::new(llt::inverse::inverse_scratch::<f64>(n, Par::Seq));
    let stack = MemStack::new(&mut buf);
    llt::inverse::inverse(out.as_mut(), l.as_ref(), Par::Seq, stack);
    for j in 0..n {
        for i in 0..j {
            out[(i, j)] = out[(j, i)];
        }
    }
    out
}

/// Solves `L Lᵀ x = b` in place.
pub fn solve_cholesky(l: &Mat<f64>, b: &mut [f64]) {
    let n = b.len();
    let rhs = MatMut::from_column_major_slice_mut(b, n, 1);
    let mut buf = MemBuffer::new(llt::solve::solve_in_place_scratch::<f64>(n, 1, Par::Seq));
    let stack = MemStack::new(&mut buf);
    llt::solve::solve_in_place(l.as_ref(), rhs, Par::Seq, stack);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize) -> Mat<f64> {
        Mat::from_fn(n, n, |i, j| {
            if i == j {
                n as f64 + 1.0
            } else {
                1.0 / (1.0 + (i + j) as f64)
            }
        })
    }

    #[test]
    fn cholesky_inverse_and_solve_agree_with_the_matrix() {
        let a = spd(7);
        let l = cholesky(&a).unwrap();
        let inv = inverse_from_cholesky(&l);
        let mut prod = Mat::zeros(7, 7);
        matmul(prod.as_mut(), a.as_ref(), inv.as_ref());
        for i in 0..7 {
            for j in 0..7 {
                assert!((prod[(i, j)] - f64::from(u8::from(i == j))).abs() < 1e-13);
            }
        }
        let mut b: Vec<f64> = (0..7).map(|i| i as f64 - 2.0).collect();
        let orig = b.clone();
        solve_cholesky(&l, &mut b);
        for i in 0..7 {
            let ab: f64 = (0..7).map(|j| a[(i, j)] * b[j]).sum();
            assert!((ab - orig[i]).abs() < 1e-13);
        }
    }

    #[test]
    fn jitter_rescues_a_singular_matrix_and_fails_on_an_indefinite_one() {
        let ones = Mat::from_fn(4, 4, |_, _| 1.0);
        let (_, jitter) = cholesky_with_jitter(&ones, "ones").unwrap();
        assert!(jitter > 0.0);
        let indefinite = Mat::from_fn(2, 2, |i, j| if i == j { 1.0 } else { 3.0 });
        let err = cholesky_with_jitter(&indefinite, "test matrix")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("test matrix") && err.contains("not positive definite"),
            "{err}"
        );
    }
}
