//! [`IlqrCost`]: the saturating quadratic-form cost the paper's GP-iLQR planner uses.

use ebpilco_api::{Cost, CostExpansion, Result, SystemSpec};
use serde::{Deserialize, Serialize};

use crate::common::{batch_dims, check_finite, check_len, check_non_negative, check_positive, saturate};

/// `c(x, ũ) = 1 − exp(−(x − x_d)ᵀ Q⁻¹ (x − x_d)) + ½ ũᵀ R̃ ũ` with `Q = diag(q)²`, on the
/// applied (squashed) input `ũ`; terminal `c_f(x) = 1 − exp(−(x − x_d)ᵀ Q_f⁻¹ (x − x_d))`.
///
/// The paper's cost also has `½ uᵀ R u` on the *unsquashed* input; a [`Cost`] only
/// sees the applied input, so that term belongs to the optimiser (`r_unsquashed` of
/// the iLQR plugin).
///
/// Angles are compared as they are, not wrapped: the cost has one basin, at
/// `x_d` (θ = +π for the cart-pole), which is what makes iLQR swing up one way.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IlqrCost {
    /// Target state `x_d`.
    pub target: Vec<f64>,
    /// Per-entry scales `q_i > 0` of the running cost, `Q = diag(q)²`, in each
    /// entry's unit: a deviation of `q_i` in entry `i` alone gives exponent 1.
    pub q: Vec<f64>,
    /// Scales of the terminal cost, `Q_f = diag(q_final)²`; absent means `q`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_final: Option<Vec<f64>>,
    /// Diagonal of `R̃ ≥ 0`, one per input, 1/(input unit)².
    pub r_squashed: Vec<f64>,
}

impl IlqrCost {
    /// The paper's cart-pole iLQR cost (state `[p, ṗ, θ, θ̇]`, upright at θ = π):
    /// `q = [2, 100, 6, 100]`, `r_squashed = [1e-3]`.
    pub fn paper_cartpole() -> Self {
        IlqrCost {
            target: vec![0.0, 0.0, std::f64::consts::PI, 0.0],
            q: vec![2.0, 100.0, 6.0, 100.0],
            q_final: None,
            r_squashed: vec![1e-3],
        }
    }
}

impl IlqrCost {
    /// The terminal scales: `q_final`, or `q` when it is absent.
    fn terminal_scales(&self) -> &[f64] {
        self.q_final.as_deref().unwrap_or(&self.q)
    }

    /// `(x − x_d)ᵀ diag(scales)⁻² (x − x_d)`.
    fn exponent(&self, x: &[f64], scales: &[f64]) -> f64 {
        x.iter()
            .zip(&self.target)
            .zip(scales)
            .map(|((v, t), s)| ((v - t) / s).powi(2))
            .sum()
    }

    /// `½ ũᵀ R̃ ũ`.
    fn input_cost(&self, u: &[f64]) -> f64 {
        0.5 * u
            .iter()
            .zip(&self.r_squashed)
            .map(|(v, r)| r * v * v)
            .sum::<f64>()
    }

    /// The state part `1 − exp(−w)` with its gradient and Hessian, for `scales`.
    fn expand_state(&self, x: &[f64], scales: &[f64]) -> (f64, Vec<f64>, Vec<f64>) {
        let nx = x.len();
        let (mut grad, mut hess) = (vec![0.0; nx], vec![0.0; nx * nx]);
        for i in 0..nx {
            let inv = 1.0 / (scales[i] * scales[i]);
            grad[i] = 2.0 * (x[i] - self.target[i]) * inv;
            hess[i * nx + i] = 2.0 * inv;
        }
        let value = saturate(self.exponent(x, scales), &mut grad, &mut hess);
        (value, grad, hess)
    }
}

#[ebpilco_api::plugin(
    summary = "the paper's iLQR cost 1 − exp(−‖x − x_d‖²_{Q⁻¹}) + ½ ũᵀR̃ũ, Q = diag(q)²; every key but q_final required",
    example = "type = \"IlqrCost\"\ntarget = [0.0, 0.0, 3.141592653589793, 0.0]\nq = [2.0, 100.0, 6.0, 100.0]\nq_final = [2.0, 100.0, 6.0, 100.0]\nr_squashed = [0.001]\n"
)]
impl Cost for IlqrCost {
    fn bind(&mut self, spec: &SystemSpec) -> Result<()> {
        let (nx, nu) = (spec.state_dim(), spec.input_dim());
        check_len("target", self.target.len(), nx, "state entry")?;
        check_finite("target", &self.target)?;
        check_len("q", self.q.len(), nx, "state entry")?;
        check_positive("q", &self.q)?;
        if let Some(q_final) = &self.q_final {
            check_len("q_final", q_final.len(), nx, "state entry")?;
            check_positive("q_final", q_final)?;
        }
        check_len("r_squashed", self.r_squashed.len(), nu, "input")?;
        check_non_negative("r_squashed", &self.r_squashed)
    }

    fn value(&self, x: &[f64], u: &[f64]) -> f64 {
        1.0 - (-self.exponent(x, &self.q)).exp() + self.input_cost(u)
    }

    fn batch_value(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        let (nx, nu) = batch_dims(x, u, out.len());
        for (p, o) in out.iter_mut().enumerate() {
            let (xp, up) = (&x[p * nx..(p + 1) * nx], &u[p * nu..(p + 1) * nu]);
            *o = 1.0 - (-self.exponent(xp, &self.q)).exp() + self.input_cost(up);
        }
    }

    fn batch_backward(&self, x: &[f64], u: &[f64], d_c: &[f64], d_x: &mut [f64], d_u: &mut [f64]) {
        let (nx, nu) = batch_dims(x, u, d_c.len());
        for (p, &w) in d_c.iter().enumerate() {
            let xp = &x[p * nx..(p + 1) * nx];
            // ∂c/∂x_i = exp(−w) · 2 (x_i − x_d,i) / q_i².
            let e = w * (-self.exponent(xp, &self.q)).exp();
            for i in 0..nx {
                d_x[p * nx + i] += e * 2.0 * (xp[i] - self.target[i]) / (self.q[i] * self.q[i]);
            }
            for j in 0..nu {
                d_u[p * nu + j] += w * self.r_squashed[j] * u[p * nu + j];
            }
        }
    }

    fn expand(&self, x: &[f64], u: &[f64]) -> CostExpansion {
        let (nx, nu) = (x.len(), u.len());
        let (state, c_x, c_xx) = self.expand_state(x, &self.q);
        let mut c_uu = vec![0.0; nu * nu];
        for j in 0..nu {
            c_uu[j * nu + j] = self.r_squashed[j];
        }
        CostExpansion {
            value: state + self.input_cost(u),
            c_x,
            c_u: u.iter().zip(&self.r_squashed).map(|(v, r)| r * v).collect(),
            c_xx,
            c_uu,
            c_ux: vec![0.0; nu * nx],
        }
    }

    fn terminal(&self, x: &[f64], _nu: usize) -> f64 {
        1.0 - (-self.exponent(x, self.terminal_scales())).exp()
    }

    fn expand_terminal(&self, x: &[f64], _nu: usize) -> CostExpansion {
        let (value, c_x, c_xx) = self.expand_state(x, self.terminal_scales());
        CostExpansion::state_only(value, c_x, c_xx, 0)
    }

    fn clone_cost(&self) -> Box<dyn Cost> {
        Box::new(self.clone())
    }
}
