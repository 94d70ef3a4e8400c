//! [`TipCost`]: PILCO's saturating cost on the distance of a link point from its goal,
//! for any planar robot whose spec has a kinematic chain.

use ebpilco_api::kinematics::{ChainScratch, PlanarChain};
use ebpilco_api::{Cost, CostExpansion, Error, Result, SystemSpec};
use serde::{Deserialize, Serialize};

use crate::common::{batch_dims, check_finite, check_len, check_positive, saturate};

/// `c(x) = 1 − exp(−½ d²/σ²)`, `d = ‖p(x) − p(x*)‖`: the distance of the origin of link
/// `point` at state `x` from where it is at the target state `x*`, both by forward
/// kinematics of the plant's chain. Input-independent; the terminal cost is the same.
///
/// The goal point is computed from the plant in use, so one config serves robots of
/// other link lengths. For the cart-pole (`point = "tip"`, `x* = [0, 0, π, 0]`) this
/// is PILCO's cost `d² = p² + 2 p L sinθ + 2 L² (1 + cosθ)`, which the EB-MC-PILCO
/// paper reports every trial in.
///
/// ```toml
/// [report_cost]
/// type = "TipCost"
/// point = "tip"                              # a link of the plant (URDF link name)
/// target = [0.0, 0.0, 3.141592653589793, 0.0] # the state at which the point is at its goal
/// width = 0.25                               # σ, m
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TipCost {
    /// The link whose frame origin is scored (for URDF plants: a link name, often a
    /// massless `tip` link on a fixed joint).
    pub point: String,
    /// The target state `x*`: the goal point is the link's position there.
    pub target: Vec<f64>,
    /// Width `σ` of the cost, m.
    pub width: f64,
    /// The plant's chain, the link index and the goal point, taken from the spec by
    /// [`Cost::bind`].
    #[serde(skip)]
    bound: Option<Bound>,
}

#[derive(Debug, Clone, PartialEq)]
struct Bound {
    chain: PlanarChain,
    link: usize,
    goal: [f64; 2],
}

impl TipCost {
    /// A cost on link `point` with target state `target` and width `width` (m); bind it
    /// to a spec ([`Cost::bind`]) before evaluating it.
    pub fn new(point: impl Into<String>, target: Vec<f64>, width: f64) -> Self {
        TipCost {
            point: point.into(),
            target,
            width,
            bound: None,
        }
    }

    fn bound(&self) -> &Bound {
        self.bound
            .as_ref()
            .expect("TipCost evaluated before Cost::bind gave it the plant's chain")
    }

    /// The squared distance `d²` of the point from its goal at state `x`.
    pub fn squared_distance(&self, x: &[f64]) -> f64 {
        let b = self.bound();
        let p = b.chain.link_position(b.link, x);
        (p[0] - b.goal[0]).powi(2) + (p[1] - b.goal[1]).powi(2)
    }

    fn scale(&self) -> f64 {
        0.5 / (self.width * self.width)
    }

    /// `c(x)` (the cost ignores the input).
    pub fn state_cost(&self, x: &[f64]) -> f64 {
        1.0 - (-self.scale() * self.squared_distance(x)).exp()
    }

    /// Expansion in `x` alone: `(c, ∇c, ∇²c)`.
    fn expand_state(&self, x: &[f64]) -> (f64, Vec<f64>, Vec<f64>) {
        let nx = x.len();
        let b = self.bound();
        let e = b.chain.link_expansion(b.link, x);
        let k = self.scale();
        let r = [e.position[0] - b.goal[0], e.position[1] - b.goal[1]];
        // g = k ‖r‖², ∇g = 2k Jᵀr, ∇²g = 2k (JᵀJ + Σ_c r_c ∇²p_c).
        let (mut grad, mut hess) = (vec![0.0; nx], vec![0.0; nx * nx]);
        for i in 0..nx {
            grad[i] = 2.0 * k * (e.jacobian[i] * r[0] + e.jacobian[nx + i] * r[1]);
            for j in 0..nx {
                let jtj = e.jacobian[i] * e.jacobian[j] + e.jacobian[nx + i] * e.jacobian[nx + j];
                let curvature = r[0] * e.hessian[0][i * nx + j] + r[1] * e.hessian[1][i * nx + j];
                hess[i * nx + j] = 2.0 * k * (jtj + curvature);
            }
        }
        let g = k * (r[0] * r[0] + r[1] * r[1]);
        let value = saturate(g, &mut grad, &mut hess);
        (value, grad, hess)
    }
}

#[ebpilco_api::plugin(
    summary = "PILCO's cost 1 − exp(−½ d²/σ²), d = distance of a link point from where it is at a target state",
    example = "type = \"TipCost\"\npoint = \"tip\"\ntarget = [0.0, 0.0, 3.141592653589793, 0.0]\nwidth = 0.25\n"
)]
impl Cost for TipCost {
    fn bind(&mut self, spec: &SystemSpec) -> Result<()> {
        let chain = spec.require_chain("TipCost")?;
        let link = chain
            .link_index(&self.point)
            .map_err(|e| Error::invalid("point", e.to_string()))?;
        check_len("target", self.target.len(), spec.state_dim(), "state entry")?;
        check_finite("target", &self.target)?;
        check_positive("width", &[self.width])?;
        let goal = chain.link_position(link, &self.target);
        self.bound = Some(Bound {
            chain: chain.clone(),
            link,
            goal,
        });
        Ok(())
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
        let b = self.bound();
        let k = self.scale();
        let mut scratch = ChainScratch::default();
        let mut jac = vec![0.0; 2 * nx];
        for (p, &w) in d_c.iter().enumerate() {
            let row = &x[p * nx..(p + 1) * nx];
            jac.fill(0.0);
            let pos = b
                .chain
                .link_position_jacobian(b.link, row, &mut scratch, &mut jac);
            let r = [pos[0] - b.goal[0], pos[1] - b.goal[1]];
            // ∂c/∂x = exp(−g) ∇g, ∇g = 2k Jᵀ r.
            let e = w * (-k * (r[0] * r[0] + r[1] * r[1])).exp() * 2.0 * k;
            for i in 0..nx {
                d_x[p * nx + i] += e * (jac[i] * r[0] + jac[nx + i] * r[1]);
            }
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
