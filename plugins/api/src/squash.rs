//! The tanh input squashing of MC-PILCO and the paper's iLQR: a smooth map from an
//! unbounded raw input `v` onto the open input interval.
//!
//! For bounds `[lo, hi]` with centre `c` and half-range `h`: `s(v) = c + h·tanh((v − c)/h)`,
//! which for symmetric bounds is the paper's `u_max tanh(v/u_max)`.

use crate::spec::Bounds;

/// `s(v)`.
pub fn squash(v: f64, b: &Bounds) -> f64 {
    let (c, h) = centre_half(b);
    c + h * ((v - c) / h).tanh()
}

/// `s(v)`, `s'(v)` and `s''(v)`. With `s̃ = s − c`: `s' = 1 − tanh²`, `s'' = −2 s̃ s'/h²`.
pub fn squash_with_derivatives(v: f64, b: &Bounds) -> (f64, f64, f64) {
    let (c, h) = centre_half(b);
    let t = ((v - c) / h).tanh();
    let d1 = 1.0 - t * t;
    (c + h * t, d1, -2.0 * t * d1 / h)
}

/// The inverse of [`squash`] for `u` strictly inside the bounds (values at or beyond a
/// bound are pulled in by 1e-12 of the half-range first).
pub fn unsquash(u: f64, b: &Bounds) -> f64 {
    let (c, h) = centre_half(b);
    let r = ((u - c) / h).clamp(-1.0 + 1e-12, 1.0 - 1e-12);
    c + h * r.atanh()
}

fn centre_half(b: &Bounds) -> (f64, f64) {
    (0.5 * (b.lower + b.upper), 0.5 * (b.upper - b.lower))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_and_inverse() {
        let b = Bounds {
            lower: -2.0,
            upper: 6.0,
        };
        for v in [-9.0, -1.0, 0.3, 2.0, 5.5, 12.0] {
            let (s, d1, d2) = squash_with_derivatives(v, &b);
            assert_eq!(s, squash(v, &b));
            let h = 1e-5;
            let fd1 = (squash(v + h, &b) - squash(v - h, &b)) / (2.0 * h);
            let fd2 =
                (squash_with_derivatives(v + h, &b).1 - squash_with_derivatives(v - h, &b).1) / (2.0 * h);
            assert!((d1 - fd1).abs() < 1e-8 && (d2 - fd2).abs() < 1e-8, "v = {v}");
            assert!(s > b.lower && s < b.upper);
            if v.abs() < 6.0 {
                assert!((unsquash(s, &b) - v).abs() < 1e-9, "v = {v}");
            }
        }
        let sym = Bounds::symmetric(10.0);
        assert!((squash(3.0, &sym) - 10.0 * (0.3f64).tanh()).abs() < 1e-15);
    }
}
