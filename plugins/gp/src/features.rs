//! The GP input features of a state and an input, taken from the [`SystemSpec`]:
//! non-angle states raw, then `sin` of every angle, then `cos` of every angle, then
//! the inputs — the MC-PILCO reference's layout, so any plant works unchanged.

use ebpilco_api::SystemSpec;
use serde::{Deserialize, Serialize};

/// Maps `(x, u)` to GP features and back-propagates through the map.
///
/// Batched feature buffers are feature-major (`D × capacity`): `f[d * cap + m]` is
/// feature `d` of particle `m`, so per-feature loops over particles are contiguous.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureMap {
    /// State indices used raw.
    pub raw: Vec<usize>,
    /// State indices that enter as `(sin, cos)`.
    pub angles: Vec<usize>,
    /// State dimension.
    pub nx: usize,
    /// Input dimension.
    pub nu: usize,
}

impl FeatureMap {
    /// The map for `spec`.
    pub fn new(spec: &SystemSpec) -> Self {
        let nx = spec.state_dim();
        FeatureMap {
            raw: (0..nx).filter(|&i| !spec.is_angle(i)).collect(),
            angles: spec.angles.clone(),
            nx,
            nu: spec.input_dim(),
        }
    }

    /// Number of features `D`.
    pub fn dim(&self) -> usize {
        self.raw.len() + 2 * self.angles.len() + self.nu
    }

    /// Feature names, e.g. `p, p_dot, theta_dot, sin(theta), cos(theta), u`.
    pub fn names(&self, spec: &SystemSpec) -> Vec<String> {
        let s = &spec.state_names;
        self.raw
            .iter()
            .map(|&i| s[i].clone())
            .chain(self.angles.iter().map(|&i| format!("sin({})", s[i])))
            .chain(self.angles.iter().map(|&i| format!("cos({})", s[i])))
            .chain(spec.input_names.iter().cloned())
            .collect()
    }

    /// Features of one row, appended to `out`.
    pub fn row(&self, x: &[f64], u: &[f64], out: &mut Vec<f64>) {
        out.extend(self.raw.iter().map(|&i| x[i]));
        out.extend(self.angles.iter().map(|&i| x[i].sin()));
        out.extend(self.angles.iter().map(|&i| x[i].cos()));
        out.extend_from_slice(u);
    }

    /// Features of `m` rows of `x` (`m × nx`) and `u` (`m × nu`) into `out`
    /// (`D × cap`, feature-major).
    pub fn batch(&self, x: &[f64], u: &[f64], m: usize, cap: usize, out: &mut [f64]) {
        let (nx, nu, na, nr) = (self.nx, self.nu, self.angles.len(), self.raw.len());
        for p in 0..m {
            let (xp, up) = (&x[p * nx..(p + 1) * nx], &u[p * nu..(p + 1) * nu]);
            for (d, &i) in self.raw.iter().enumerate() {
                out[d * cap + p] = xp[i];
            }
            for (a, &i) in self.angles.iter().enumerate() {
                let (s, c) = xp[i].sin_cos();
                out[(nr + a) * cap + p] = s;
                out[(nr + na + a) * cap + p] = c;
            }
            for k in 0..nu {
                out[(nr + 2 * na + k) * cap + p] = up[k];
            }
        }
    }

    /// Chain rule through [`Self::batch`]: adds `∂L/∂x` (`m × nx`) and `∂L/∂u`
    /// (`m × nu`) given `∂L/∂features` (`D × cap`).
    pub fn backward(
        &self,
        x: &[f64],
        m: usize,
        cap: usize,
        d_feat: &[f64],
        d_x: &mut [f64],
        d_u: &mut [f64],
    ) {
        let (nx, nu, na, nr) = (self.nx, self.nu, self.angles.len(), self.raw.len());
        for p in 0..m {
            for (d, &i) in self.raw.iter().enumerate() {
                d_x[p * nx + i] += d_feat[d * cap + p];
            }
            for (a, &i) in self.angles.iter().enumerate() {
                let (s, c) = x[p * nx + i].sin_cos();
                d_x[p * nx + i] += d_feat[(nr + a) * cap + p] * c - d_feat[(nr + na + a) * cap + p] * s;
            }
            for k in 0..nu {
                d_u[p * nu + k] += d_feat[(nr + 2 * na + k) * cap + p];
            }
        }
    }
}
