//! A small symmetric eigen-solver (cyclic Jacobi) for regularising `Q_vv`, which is
//! `nu × nu` with `nu` a handful at most: Jacobi is exact to round-off, needs no
//! allocation and is simple enough to trust.

/// Sweeps after which Jacobi gives up; it converges quadratically, so a few sweeps
/// reach round-off for any matrix of the sizes met here.
const MAX_SWEEPS: usize = 64;

/// Eigen-decomposition `A = V diag(λ) Vᵀ` of the symmetric `n × n` row-major `a`.
///
/// `a` is overwritten (it ends up diagonal, holding λ); `vectors` receives the
/// orthonormal eigenvectors as columns (`vectors[i * n + k]` is entry `i` of vector
/// `k`) and `values` the eigenvalues, unsorted.
pub(crate) fn symmetric_eigen(a: &mut [f64], n: usize, vectors: &mut [f64], values: &mut [f64]) {
    for i in 0..n {
        for k in 0..n {
            vectors[i * n + k] = f64::from(u8::from(i == k));
        }
    }
    let scale: f64 = a.iter().map(|v| v * v).sum::<f64>();
    for _ in 0..MAX_SWEEPS {
        let off: f64 = (0..n)
            .flat_map(|p| (p + 1..n).map(move |q| (p, q)))
            .map(|(p, q)| a[p * n + q] * a[p * n + q])
            .sum();
        // Off-diagonal mass at round-off level of the whole matrix: diagonal enough.
        if off <= 1e-32 * scale || !off.is_finite() {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                rotate(a, n, vectors, p, q);
            }
        }
    }
    for (i, v) in values.iter_mut().enumerate().take(n) {
        *v = a[i * n + i];
    }
}

/// One Jacobi rotation `A ← Jᵀ A J`, `V ← V J` in the `(p, q)` plane that zeroes
/// `a_pq`: with `J_pp = J_qq = c`, `J_pq = s`, `J_qp = −s` and `t = s/c`, `a'_pq = 0`
/// gives `t² + 2θt − 1 = 0` with `θ = (a_qq − a_pp)/(2 a_pq)`; the smaller root keeps
/// the rotation below 45° (the stable choice).
fn rotate(a: &mut [f64], n: usize, vectors: &mut [f64], p: usize, q: usize) {
    let apq = a[p * n + q];
    if apq == 0.0 {
        return;
    }
    let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
    let t = if theta >= 0.0 {
        1.0 / (theta + (theta * theta + 1.0).sqrt())
    } else {
        -1.0 / (-theta + (theta * theta + 1.0).sqrt())
    };
    let c = 1.0 / (t * t + 1.0).sqrt();
    let s = t * c;
    for k in 0..n {
        let (akp, akq) = (a[k * n + p], a[k * n + q]);
        a[k * n + p] = c * akp - s * akq;
        a[k * n + q] = s * akp + c * akq;
    }
    for k in 0..n {
        let (apk, aqk) = (a[p * n + k], a[q * n + k]);
        a[p * n + k] = c * apk - s * aqk;
        a[q * n + k] = s * apk + c * aqk;
    }
    // Exactly zero by construction; round-off would otherwise linger.
    a[p * n + q] = 0.0;
    a[q * n + p] = 0.0;
    for k in 0..n {
        let (vkp, vkq) = (vectors[k * n + p], vectors[k * n + q]);
        vectors[k * n + p] = c * vkp - s * vkq;
        vectors[k * n + q] = s * vkp + c * vkq;
    }
}

/// Writes `H = V diag(1 / max(|λ_k|, γ)) Vᵀ` into `inverse`: the inverse of the
/// symmetric `m` with every eigenvalue below `γ` raised — negative ones to their
/// magnitude, and all to at least `γ`. NaN eigenvalues stay NaN, so a non-finite `m`
/// gives a non-finite `H` for the caller to detect.
///
/// Where `m` is positive definite with eigenvalues ≥ `γ` this is the exact inverse
/// (iLQR is then Newton's method, exact on linear-quadratic problems). Flipping a
/// negative eigenvalue instead of clamping it to `γ` keeps the step along that
/// direction downhill *and* scaled by the curvature actually there; clamping it to a
/// small `γ` gives a step of size `|Q_v|/γ`, which the line search then has to
/// backtrack from (on a pendulum swing-up flipping saved a third of the iterations).
///
/// `a`, `vectors` and `values` are scratch (`n²`, `n²`, `n`); `m` is left intact.
pub(crate) fn regularized_inverse(
    m: &[f64],
    n: usize,
    gamma: f64,
    a: &mut [f64],
    vectors: &mut [f64],
    values: &mut [f64],
    inverse: &mut [f64],
) {
    a[..n * n].copy_from_slice(&m[..n * n]);
    symmetric_eigen(a, n, vectors, values);
    for v in values.iter_mut().take(n) {
        if *v < gamma {
            *v = v.abs().max(gamma);
        }
    }
    for i in 0..n {
        for j in 0..n {
            inverse[i * n + j] = (0..n)
                .map(|k| vectors[i * n + k] * vectors[j * n + k] / values[k])
                .sum();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A symmetric `n × n` matrix with entries from a fixed pseudo-random sequence.
    fn symmetric(n: usize, seed: u64) -> Vec<f64> {
        let mut state = seed;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in i..n {
                let v = next();
                a[i * n + j] = v;
                a[j * n + i] = v;
            }
        }
        a
    }

    #[test]
    fn decomposes_symmetric_matrices() {
        for n in 1..=6 {
            for seed in 0..5 {
                let m = symmetric(n, seed + 10 * n as u64);
                let (mut a, mut v, mut l) = (m.clone(), vec![0.0; n * n], vec![0.0; n]);
                symmetric_eigen(&mut a, n, &mut v, &mut l);
                for i in 0..n {
                    for j in 0..n {
                        // V diag(λ) Vᵀ = M and Vᵀ V = I.
                        let rebuilt: f64 = (0..n).map(|k| v[i * n + k] * l[k] * v[j * n + k]).sum();
                        assert!(
                            (rebuilt - m[i * n + j]).abs() < 1e-13,
                            "n {n}: {rebuilt} vs {}",
                            m[i * n + j]
                        );
                        let gram: f64 = (0..n).map(|k| v[k * n + i] * v[k * n + j]).sum();
                        assert!((gram - f64::from(u8::from(i == j))).abs() < 1e-13);
                    }
                }
            }
        }
    }

    #[test]
    fn handles_diagonal_and_repeated_eigenvalues() {
        let mut a = vec![2.0, 0.0, 0.0, 2.0];
        let (mut v, mut l) = (vec![0.0; 4], vec![0.0; 2]);
        symmetric_eigen(&mut a, 2, &mut v, &mut l);
        assert_eq!(l, vec![2.0, 2.0]);
        assert_eq!(v, vec![1.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn regularized_inverse_raises_small_eigenvalues_only() {
        // Eigenvalues 3 and −1 (eigenvectors (1, ±1)/√2), and 3 and −0.2.
        let (mut a, mut v, mut l, mut h) = ([0.0; 4], [0.0; 4], [0.0; 2], [0.0; 4]);
        for (m, gamma, minus) in [([1.0, 2.0, 2.0, 1.0], 0.5, 1.0), ([1.4, 1.6, 1.6, 1.4], 0.5, 0.5)] {
            regularized_inverse(&m, 2, gamma, &mut a, &mut v, &mut l, &mut h);
            // H = (1/3) e₊e₊ᵀ + (1/max(|λ₋|, γ)) e₋e₋ᵀ.
            let want = [
                0.5 * (1.0 / 3.0 + 1.0 / minus),
                0.5 * (1.0 / 3.0 - 1.0 / minus),
                0.5 * (1.0 / 3.0 - 1.0 / minus),
                0.5 * (1.0 / 3.0 + 1.0 / minus),
            ];
            for (g, w) in h.iter().zip(&want) {
                assert!((g - w).abs() < 1e-14, "{h:?} vs {want:?}");
            }
        }
        // A well-conditioned matrix is inverted exactly.
        let m = [4.0, 1.0, 1.0, 3.0];
        regularized_inverse(&m, 2, 1e-6, &mut a, &mut v, &mut l, &mut h);
        let want = [3.0 / 11.0, -1.0 / 11.0, -1.0 / 11.0, 4.0 / 11.0];
        for (g, w) in h.iter().zip(&want) {
            assert!((g - w).abs() < 1e-15);
        }
    }
}
