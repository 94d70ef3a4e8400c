//! The [`Cost`] trait: the per-step cost of a state and an applied input.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::spec::SystemSpec;

/// Value and first and second derivatives of a cost at one `(x, u)`. Matrices are
/// row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CostExpansion {
    /// `c(x, u)`.
    pub value: f64,
    /// `∂c/∂x` (`nx`).
    pub c_x: Vec<f64>,
    /// `∂c/∂u` (`nu`).
    pub c_u: Vec<f64>,
    /// `∂²c/∂x²` (`nx × nx`).
    pub c_xx: Vec<f64>,
    /// `∂²c/∂u²` (`nu × nu`).
    pub c_uu: Vec<f64>,
    /// `∂²c/∂u∂x` (`nu × nx`).
    pub c_ux: Vec<f64>,
}

impl CostExpansion {
    /// The expansion of a cost that does not depend on the input: `nu` zero input
    /// terms (none for a terminal expansion, `nu = 0`).
    pub fn state_only(value: f64, c_x: Vec<f64>, c_xx: Vec<f64>, nu: usize) -> Self {
        let nx = c_x.len();
        CostExpansion {
            value,
            c_x,
            c_u: vec![0.0; nu],
            c_xx,
            c_uu: vec![0.0; nu * nu],
            c_ux: vec![0.0; nu * nx],
        }
    }
}

/// A running cost `c(x, u)`, where `u` is the input as applied to the system (after
/// any squashing), and its terminal form `c_f(x)`.
///
/// MC-PILCO uses the batched value with its reverse-mode gradient; iLQR uses the
/// quadratic expansion. The conformance kit ([`crate::testing::check_cost`]) checks
/// every derivative against finite differences.
///
/// # Example
///
/// A quadratic regulator cost `c(x, u) = ½ q ‖x‖² + ½ r ‖u‖²`, passing the kit:
///
/// ```
/// use ebpilco_api::spec::{Bounds, SystemSpec};
/// use ebpilco_api::{Cost, CostExpansion, Result};
/// use serde::{Deserialize, Serialize};
///
/// #[derive(Debug, Clone, Serialize, Deserialize)]
/// struct Quadratic {
///     q: f64,
///     r: f64,
/// }
///
/// #[ebpilco_api::plugin(summary = "a quadratic cost q·|x|² + r·|u|²", example = "type = \"Quadratic\"\nq = 1.0\nr = 0.01\n")]
/// impl Cost for Quadratic {
///     fn bind(&mut self, _spec: &SystemSpec) -> Result<()> {
///         Ok(())
///     }
///     fn value(&self, x: &[f64], u: &[f64]) -> f64 {
///         let sq = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>();
///         0.5 * self.q * sq(x) + 0.5 * self.r * sq(u)
///     }
///     fn batch_backward(
///         &self,
///         x: &[f64],
///         u: &[f64],
///         d_c: &[f64],
///         d_x: &mut [f64],
///         d_u: &mut [f64],
///     ) {
///         let (nx, nu) = (x.len() / d_c.len(), u.len() / d_c.len());
///         for (p, g) in d_c.iter().enumerate() {
///             (0..nx).for_each(|i| d_x[p * nx + i] += g * self.q * x[p * nx + i]);
///             (0..nu).for_each(|k| d_u[p * nu + k] += g * self.r * u[p * nu + k]);
///         }
///     }
///     fn expand(&self, x: &[f64], u: &[f64]) -> CostExpansion {
///         let (nx, nu) = (x.len(), u.len());
///         let eye = |n: usize, s: f64| {
///             (0..n * n).map(|k| if k % (n + 1) == 0 { s } else { 0.0 }).collect()
///         };
///         CostExpansion {
///             value: self.value(x, u),
///             c_x: x.iter().map(|v| self.q * v).collect(),
///             c_u: u.iter().map(|v| self.r * v).collect(),
///             c_xx: eye(nx, self.q),
///             c_uu: eye(nu, self.r),
///             c_ux: vec![0.0; nu * nx],
///         }
///     }
///     fn clone_cost(&self) -> Box<dyn Cost> {
///         Box::new(self.clone())
///     }
/// }
///
/// let spec = SystemSpec {
///     state_names: vec!["p".into(), "p_dot".into()],
///     input_names: vec!["force".into()],
///     dt: 0.05,
///     input_bounds: vec![Bounds::symmetric(1.0)],
///     angles: vec![],
///     position_velocity: vec![],
///     chain: None,
/// };
/// let points = vec![(vec![0.3, -1.0], vec![0.5]), (vec![2.0, 0.1], vec![-0.2])];
/// ebpilco_api::testing::check_cost(&Quadratic { q: 2.0, r: 0.1 }, &spec, &points);
/// ```
#[typetag::serde(tag = "type")]
pub trait Cost: std::fmt::Debug + Send + Sync {
    /// Checks the cost's parameters against the system (dimensions, indices, link
    /// names) and takes from `spec` what evaluating the cost needs (a cost on a link
    /// point keeps the plant's kinematic chain). Called once before the cost is
    /// evaluated, and again whenever it is used on another plant.
    fn bind(&mut self, spec: &SystemSpec) -> Result<()>;

    /// `c(x, u)`.
    fn value(&self, x: &[f64], u: &[f64]) -> f64;

    /// Values of `m` rows (`x`: `m × nx`, `u`: `m × nu`) into `out` (`m`).
    fn batch_value(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        let m = out.len();
        let (nx, nu) = (x.len() / m.max(1), u.len() / m.max(1));
        for (p, o) in out.iter_mut().enumerate() {
            *o = self.value(&x[p * nx..(p + 1) * nx], &u[p * nu..(p + 1) * nu]);
        }
    }

    /// Reverse mode of [`Self::batch_value`]: given `∂L/∂c` per row, *adds* `∂L/∂x`
    /// (`m × nx`) and `∂L/∂u` (`m × nu`).
    fn batch_backward(&self, x: &[f64], u: &[f64], d_c: &[f64], d_x: &mut [f64], d_u: &mut [f64]);

    /// Value, gradient and Hessian at `(x, u)`.
    fn expand(&self, x: &[f64], u: &[f64]) -> CostExpansion;

    /// Terminal cost `c_f(x)`; by default the running cost at zero input.
    fn terminal(&self, x: &[f64], nu: usize) -> f64 {
        self.value(x, &vec![0.0; nu])
    }

    /// Expansion of [`Self::terminal`] (its `u` parts are empty); by default the running
    /// cost's expansion at zero input.
    fn expand_terminal(&self, x: &[f64], nu: usize) -> CostExpansion {
        let mut e = self.expand(x, &vec![0.0; nu]);
        e.value = self.terminal(x, nu);
        e.c_u.clear();
        e.c_uu.clear();
        e.c_ux.clear();
        e
    }

    /// A boxed copy.
    fn clone_cost(&self) -> Box<dyn Cost>;
}

impl Clone for Box<dyn Cost> {
    fn clone(&self) -> Self {
        self.clone_cost()
    }
}
