//! [`SaturatingCost`]: MC-PILCO's saturating distance-to-target cost.

use ebpilco_api::{Cost, CostExpansion, Error, Result, SystemSpec};
use serde::{Deserialize, Serialize};

use crate::common::{batch_dims, check_finite, check_index, check_len, check_positive, saturate, sign};

/// `c(x) = 1 − exp(−Σ_i (a_i − target_i)² / ℓ_i²)` with `a_i = |x_{e_i}|` for entries
/// marked `absolute` and `a_i = x_{e_i}` otherwise, over the selected state entries
/// `e_i`. Input-independent; the terminal cost is the same function.
///
/// Every key is required. The MC-PILCO cart-pole cost
/// `1 − exp(−(|θ| − π)²/3² − p²/1²)`, minimal for the pole upright either way round
/// (θ = ±π), is [`SaturatingCost::mc_pilco_cartpole`].
///
/// `|·|` has a kink at 0. There the gradient is taken with `sign(0) = 0` (so an
/// absolute entry at exactly 0 contributes no gradient), and the exponent's curvature
/// in that entry with the value `2/ℓ²` it has on both sides of the kink. Away from 0
/// both are exact. (A gradient-based optimiser started at exactly θ = 0 therefore
/// sees no pull in θ from this cost: start it off the kink.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SaturatingCost {
    /// State indices `e_i` of the compared entries.
    pub entries: Vec<usize>,
    /// Target per entry.
    pub target: Vec<f64>,
    /// Lengthscale `ℓ_i > 0` per entry, in the entry's unit.
    pub lengthscales: Vec<f64>,
    /// Whether entry `i` is compared by its absolute value (`|θ|`, so that both
    /// upright positions of a pole count).
    pub absolute: Vec<bool>,
}

impl SaturatingCost {
    /// The MC-PILCO reference's cart-pole cost (state `[p, ṗ, θ, θ̇]`):
    /// `1 − exp(−(|θ| − π)²/3² − p²/1²)`.
    pub fn mc_pilco_cartpole() -> Self {
        SaturatingCost {
            entries: vec![2, 0],
            target: vec![std::f64::consts::PI, 0.0],
            lengthscales: vec![3.0, 1.0],
            absolute: vec![true, false],
        }
    }
}

impl SaturatingCost {
    /// The compared value `a_i` of entry `i` and `da_i/dx_{e_i}`.
    fn compared(&self, i: usize, x: &[f64]) -> (f64, f64) {
        let v = x[self.entries[i]];
        if self.absolute[i] {
            (v.abs(), sign(v))
        } else {
            (v, 1.0)
        }
    }

    /// The exponent `g(x) = Σ_i ((a_i − target_i)/ℓ_i)²`.
    fn exponent(&self, x: &[f64]) -> f64 {
        (0..self.entries.len())
            .map(|i| ((self.compared(i, x).0 - self.target[i]) / self.lengthscales[i]).powi(2))
            .sum()
    }

    /// `c(x)` (the cost ignores the input).
    pub fn state_cost(&self, x: &[f64]) -> f64 {
        1.0 - (-self.exponent(x)).exp()
    }

    /// Adds `scale · ∂c/∂x` to `d_x`.
    fn add_gradient(&self, x: &[f64], scale: f64, d_x: &mut [f64]) {
        let e = (-self.exponent(x)).exp();
        for i in 0..self.entries.len() {
            let (a, da) = self.compared(i, x);
            let l2 = self.lengthscales[i].powi(2);
            d_x[self.entries[i]] += scale * e * 2.0 * (a - self.target[i]) / l2 * da;
        }
    }

    /// Expansion in `x` alone: `(c, ∇c, ∇²c)`.
    fn expand_state(&self, x: &[f64]) -> (f64, Vec<f64>, Vec<f64>) {
        let nx = x.len();
        let (mut grad, mut hess) = (vec![0.0; nx], vec![0.0; nx * nx]);
        let mut g = 0.0;
        for i in 0..self.entries.len() {
            let (a, da) = self.compared(i, x);
            let (j, l2) = (self.entries[i], self.lengthscales[i].powi(2));
            let r = a - self.target[i];
            g += r * r / l2;
            grad[j] += 2.0 * r / l2 * da;
            // (da)² = 1 on both sides of the kink; use it at 0 too (see the type docs).
            hess[j * nx + j] += 2.0 / l2;
        }
        let c = saturate(g, &mut grad, &mut hess);
        (c, grad, hess)
    }
}

#[ebpilco_api::plugin(
    summary = "MC-PILCO's saturating cost 1 − exp(−Σ ((|x_i| or x_i) − target_i)²/ℓ_i²); every key required",
    example = "type = \"SaturatingCost\"\nentries = [2, 0]\ntarget = [3.141592653589793, 0.0]\nlengthscales = [3.0, 1.0]\nabsolute = [true, false]\n"
)]
impl Cost for SaturatingCost {
    fn bind(&mut self, spec: &SystemSpec) -> Result<()> {
        let n = self.entries.len();
        if n == 0 {
            return Err(Error::invalid("entries", "must select at least one state entry"));
        }
        for &e in &self.entries {
            check_index("entries", e, spec.state_dim())?;
        }
        check_len("target", self.target.len(), n, "entry in `entries`")?;
        check_len("lengthscales", self.lengthscales.len(), n, "entry in `entries`")?;
        check_len("absolute", self.absolute.len(), n, "entry in `entries`")?;
        check_finite("target", &self.target)?;
        check_positive("lengthscales", &self.lengthscales)
    }

    fn value(&self, x: &[f64], _u: &[f64]) -> f64 {
        self.state_cost(x)
    }

    fn batch_value(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        let (nx, _) = batch_dims(x, u, out.len());
        for (o, row) in out.iter_mut().zip(x.chunks_exact(nx.max(1))) {
            *o = self.state_cost(row);
        }
    }

    fn batch_backward(&self, x: &[f64], u: &[f64], d_c: &[f64], d_x: &mut [f64], _d_u: &mut [f64]) {
        let (nx, _) = batch_dims(x, u, d_c.len());
        for (p, &w) in d_c.iter().enumerate() {
            let rows = p * nx..(p + 1) * nx;
            self.add_gradient(&x[rows.clone()], w, &mut d_x[rows]);
        }
    }

    fn expand(&self, x: &[f64], u: &[f64]) -> CostExpansion {
        let (value, c_x, c_xx) = self.expand_state(x);
        CostExpansion::state_only(value, c_x, c_xx, u.len())
    }

    // `terminal` and `expand_terminal`: the trait's defaults (the running cost at
    // zero input) are exact for an input-independent cost.

    fn clone_cost(&self) -> Box<dyn Cost> {
        Box::new(self.clone())
    }
}
