//! The input maps of one optimisation: the shared [`Squashing`] per input, or the
//! identity.

use ebpilco_api::Bounds;
pub use ebpilco_api::squash::Squashing;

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
