//! [`Squashing`]: the map from raw to applied input that keeps inputs in bounds.

use ebpilco_api::Bounds;

/// The margin that keeps [`Squashing::inverse`] finite at (and beyond) the bounds.
const EDGE: f64 = 1e-12;

/// `s(v) = c + h tanh((v − c)/h)` for bounds `[lower, upper]`, with midpoint `c` and
/// half-range `h`. For symmetric bounds `±u_max` this is the paper's
/// `u_max tanh(v/u_max)`: the identity to first order around `c`, and onto the open
/// interval `(lower, upper)`.
///
/// With `z = (v − c)/h`: `s'(v) = 1 − tanh²z` and
/// `s''(v) = −2 tanh z (1 − tanh²z)/h = −2 (s − c) s'/h²`.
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
        let z = ((u - self.center) / self.half_range).clamp(-1.0 + EDGE, 1.0 - EDGE);
        self.center + self.half_range * z.atanh()
    }
}

/// The input maps of one optimisation: [`Squashing`] per input, or the identity.
#[derive(Debug, Clone)]
pub(crate) struct InputMaps {
    /// One per input; unused when `enabled` is false.
    maps: Vec<Squashing>,
    enabled: bool,
}

impl InputMaps {
    /// Squashing into each of `bounds` when `enabled`, else the identity.
    pub(crate) fn new(bounds: &[Bounds], enabled: bool) -> Self {
        InputMaps {
            maps: bounds.iter().map(Squashing::from_bounds).collect(),
            enabled,
        }
    }

    /// `(u_j, ∂u_j/∂v_j, ∂²u_j/∂v_j²)` for input `j` at raw value `v`.
    pub(crate) fn eval(&self, j: usize, v: f64) -> (f64, f64, f64) {
        if self.enabled {
            self.maps[j].derivatives(v)
        } else {
            (v, 1.0, 0.0)
        }
    }

    /// Writes the applied inputs of raw inputs `v` into `u`.
    pub(crate) fn apply(&self, v: &[f64], u: &mut [f64]) {
        for (j, (uj, &vj)) in u.iter_mut().zip(v).enumerate() {
            *uj = if self.enabled { self.maps[j].value(vj) } else { vj };
        }
    }
}
