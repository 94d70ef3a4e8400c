//! The few dense row-major products the backward pass needs, accumulating into
//! preallocated outputs so that the per-step loop allocates nothing.

/// `out += A B` for `A` (`r × n`) and `B` (`n × m`); `out` is `r × m`.
pub(crate) fn add_mul(a: &[f64], b: &[f64], r: usize, n: usize, m: usize, out: &mut [f64]) {
    for i in 0..r {
        for k in 0..n {
            let aik = a[i * n + k];
            if aik == 0.0 {
                continue;
            }
            for j in 0..m {
                out[i * m + j] += aik * b[k * m + j];
            }
        }
    }
}

/// `out += Aᵀ B` for `A` (`r × n`) and `B` (`r × m`); `out` is `n × m`.
pub(crate) fn add_mul_tn(a: &[f64], b: &[f64], r: usize, n: usize, m: usize, out: &mut [f64]) {
    for k in 0..r {
        for i in 0..n {
            let aki = a[k * n + i];
            if aki == 0.0 {
                continue;
            }
            for j in 0..m {
                out[i * m + j] += aki * b[k * m + j];
            }
        }
    }
}

/// Replaces the square `n × n` matrix `a` by `(A + Aᵀ)/2`, removing the asymmetry
/// that round-off leaves in products like `fᵀ V f`.
pub(crate) fn symmetrize(a: &mut [f64], n: usize) {
    for i in 0..n {
        for j in i + 1..n {
            let mean = 0.5 * (a[i * n + j] + a[j * n + i]);
            a[i * n + j] = mean;
            a[j * n + i] = mean;
        }
    }
}

/// `Σ a_i b_i`.
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Whether every entry is finite.
pub(crate) fn all_finite(a: &[f64]) -> bool {
    a.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_match_the_definitions() {
        // A: 2×3, B: 3×2.
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let b = [7.0, 8.0, 9.0, 10.0, 11.0, 12.0];
        let mut ab = [1.0; 4];
        add_mul(&a, &b, 2, 3, 2, &mut ab);
        assert_eq!(ab, [59.0, 65.0, 140.0, 155.0]);
        // Aᵀ C for C: 2×2 → 3×2.
        let c = [1.0, 0.0, 0.0, 2.0];
        let mut atc = [0.0; 6];
        add_mul_tn(&a, &c, 2, 3, 2, &mut atc);
        assert_eq!(atc, [1.0, 8.0, 2.0, 10.0, 3.0, 12.0]);
    }
}
