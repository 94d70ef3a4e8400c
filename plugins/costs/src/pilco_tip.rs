//! [`PilcoTipCost`]: PILCO's cost on the distance of the pole tip from upright.

use ebpilco_api::{Cost, CostExpansion, Error, PluginInfo, Result, SystemSpec, register_plugin};
use serde::{Deserialize, Serialize};

use crate::common::{batch_dims, check_index, check_positive};

/// `c(x) = 1 − exp(−½ d² / σ²)` with
/// `d² = p² + 2 p L sinθ + 2 L² (1 + cosθ)`, the squared distance of the tip of a
/// pole of length `L` on a cart at `p` (θ = 0 hanging down) from the upright tip over
/// `p = 0`, i.e. from `(0, L)`. Input-independent; the terminal cost is the same.
///
/// The paper reports all cumulative costs in this cost, for comparison with PILCO.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PilcoTipCost {
    /// State index of the cart position `p` (default 0).
    pub position: usize,
    /// State index of the pole angle θ (default 2).
    pub angle: usize,
    /// Pole length `L` in m (default 0.5).
    pub length: f64,
    /// Width `σ` of the cost in m (default 0.25).
    pub width: f64,
}

impl Default for PilcoTipCost {
    fn default() -> Self {
        PilcoTipCost {
            position: 0,
            angle: 2,
            length: 0.5,
            width: 0.25,
        }
    }
}

impl PilcoTipCost {
    /// The squared tip distance `d²` at position `p` and angle `theta`.
    pub fn squared_distance(&self, p: f64, theta: f64) -> f64 {
        let l = self.length;
        let (s, c) = theta.sin_cos();
        p * p + 2.0 * p * l * s + 2.0 * l * l * (1.0 + c)
    }

    /// The exponent `g = d² / (2σ²)` and its gradient in `(p, θ)`.
    fn exponent_and_gradient(&self, x: &[f64]) -> (f64, [f64; 2]) {
        let (p, l) = (x[self.position], self.length);
        let (s, c) = x[self.angle].sin_cos();
        let k = 0.5 / (self.width * self.width);
        let g = k * (p * p + 2.0 * p * l * s + 2.0 * l * l * (1.0 + c));
        let g_p = k * (2.0 * p + 2.0 * l * s);
        let g_theta = k * (2.0 * p * l * c - 2.0 * l * l * s);
        (g, [g_p, g_theta])
    }

    /// `c(x)` (the cost ignores the input).
    pub fn state_cost(&self, x: &[f64]) -> f64 {
        1.0 - (-self.exponent_and_gradient(x).0).exp()
    }

    /// Expansion in `x` alone: `(c, ∇c, ∇²c)`.
    fn expand_state(&self, x: &[f64]) -> (f64, Vec<f64>, Vec<f64>) {
        let nx = x.len();
        let (ip, it) = (self.position, self.angle);
        let (g, [g_p, g_t]) = self.exponent_and_gradient(x);
        let (p, l) = (x[ip], self.length);
        let (s, c) = x[it].sin_cos();
        let k = 0.5 / (self.width * self.width);
        // Second derivatives of g in (p, θ).
        let g_pp = 2.0 * k;
        let g_pt = k * 2.0 * l * c;
        let g_tt = k * (-2.0 * p * l * s - 2.0 * l * l * c);
        let e = (-g).exp();
        let (mut grad, mut hess) = (vec![0.0; nx], vec![0.0; nx * nx]);
        grad[ip] = e * g_p;
        grad[it] = e * g_t;
        // ∇²c = e (∇²g − ∇g ∇gᵀ), non-zero only in the (p, θ) block.
        hess[ip * nx + ip] = e * (g_pp - g_p * g_p);
        hess[it * nx + it] = e * (g_tt - g_t * g_t);
        hess[ip * nx + it] = e * (g_pt - g_p * g_t);
        hess[it * nx + ip] = hess[ip * nx + it];
        (1.0 - e, grad, hess)
    }
}

#[typetag::serde]
impl Cost for PilcoTipCost {
    fn check(&self, spec: &SystemSpec) -> Result<()> {
        check_index("position", self.position, spec.state_dim())?;
        check_index("angle", self.angle, spec.state_dim())?;
        if self.position == self.angle {
            return Err(Error::invalid(
                "angle",
                format!("is the same state entry ({}) as `position`", self.angle),
            ));
        }
        check_positive("length", &[self.length])?;
        check_positive("width", &[self.width])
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
            let (g, [g_p, g_t]) = self.exponent_and_gradient(&x[p * nx..(p + 1) * nx]);
            let e = w * (-g).exp();
            d_x[p * nx + self.position] += e * g_p;
            d_x[p * nx + self.angle] += e * g_t;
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

register_plugin!(PluginInfo {
    kind: "cost",
    name: "PilcoTipCost",
    summary: "PILCO's reporting cost 1 − exp(−½ d²/σ²), d = distance of the pole tip from upright",
    example: "type = \"PilcoTipCost\"\nposition = 0\nangle = 2\nlength = 0.5\nwidth = 0.25\n",
});
