//! The tanh input squashing of MC-PILCO and the paper's iLQR: a smooth map from an
//! unbounded raw input `v` onto the open input interval. One implementation, used by
//! the policies, the iLQR optimiser and the pretraining targets.

use crate::spec::Bounds;

/// The margin that keeps [`Squashing::inverse`] finite at (and beyond) the bounds.
const EDGE: f64 = 1e-12;

/// `s(v) = c + h tanh((v − c)/h)` for bounds `[lower, upper]`, with midpoint `c` and
/// half-range `h`. For symmetric bounds `±u_max` this is the paper's
/// `u_max tanh(v/u_max)`: the identity to first order around `c`, and onto the open
/// interval `(lower, upper)`.
///
/// With `z = (v − c)/h`: `s'(v) = 1 − tanh²z` and
/// `s''(v) = −2 tanh z (1 − tanh²z)/h = −2 (s − c) s'/h²`.
///
/// ```
/// use ebpilco_api::squash::Squashing;
/// let s = Squashing::new(-10.0, 10.0);
/// assert!((s.value(3.0) - 10.0 * 0.3f64.tanh()).abs() < 1e-15);
/// let (value, slope, _) = s.derivatives(0.0);
/// assert_eq!((value, slope), (0.0, 1.0));
/// assert!((s.inverse(s.value(4.0)) - 4.0).abs() < 1e-12);
/// assert!(s.inverse(10.0).is_finite()); // a bound maps to a large, finite raw input
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Squashing {
    /// Midpoint `c` of the bounds.
    pub center: f64,
    /// Half-range `h > 0` of the bounds.
    pub half_range: f64,
}

impl Squashing {
    /// The squashing into `[lower, upper]` (`lower < upper`).
    pub fn new(lower: f64, upper: f64) -> Self {
        Squashing {
            center: 0.5 * (lower + upper),
            half_range: 0.5 * (upper - lower),
        }
    }

    /// The squashing into `bounds`.
    pub fn from_bounds(bounds: &Bounds) -> Self {
        Self::new(bounds.lower, bounds.upper)
    }

    /// `s(v)`.
    pub fn value(&self, v: f64) -> f64 {
        self.center + self.half_range * ((v - self.center) / self.half_range).tanh()
    }

    /// `(s(v), s'(v), s''(v))`.
    pub fn derivatives(&self, v: f64) -> (f64, f64, f64) {
        let t = ((v - self.center) / self.half_range).tanh();
        let d1 = 1.0 - t * t;
        (
            self.center + self.half_range * t,
            d1,
            -2.0 * t * d1 / self.half_range,
        )
    }

    /// `s⁻¹(u) = c + h atanh((u − c)/h)`, with `(u − c)/h` clamped into
    /// `[−1 + 1e-12, 1 − 1e-12]` so that values at or outside the bounds map to large
    /// but finite raw inputs.
    pub fn inverse(&self, u: f64) -> f64 {
        self.inverse_within(u, 1.0 - EDGE)
    }

    /// `s⁻¹(u)` with `(u − c)/h` clamped into `[−fraction, fraction]`: how far toward
    /// a bound an input is taken at its value (`0 < fraction < 1`).
    pub fn inverse_within(&self, u: f64, fraction: f64) -> f64 {
        let z = ((u - self.center) / self.half_range).clamp(-fraction, fraction);
        self.center + self.half_range * z.atanh()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Derivatives against central differences, the inverse, bounds respected, on
    /// asymmetric bounds.
    #[test]
    fn derivatives_and_inverse() {
        let s = Squashing::new(-2.0, 6.0);
        for v in [-9.0, -1.0, 0.3, 2.0, 5.5, 12.0] {
            let (value, d1, d2) = s.derivatives(v);
            assert_eq!(value, s.value(v));
            let h = 1e-5;
            let fd1 = (s.value(v + h) - s.value(v - h)) / (2.0 * h);
            let fd2 = (s.derivatives(v + h).1 - s.derivatives(v - h).1) / (2.0 * h);
            assert!((d1 - fd1).abs() < 1e-8 && (d2 - fd2).abs() < 1e-8, "v = {v}");
            assert!(value > -2.0 && value < 6.0);
            if v.abs() < 6.0 {
                assert!((s.inverse(value) - v).abs() < 1e-9, "v = {v}");
            }
        }
        // The clamped inverse stops at the fraction of the half-range.
        assert_eq!(s.inverse_within(6.0, 0.5), 2.0 + 4.0 * 0.5f64.atanh());
    }
}
