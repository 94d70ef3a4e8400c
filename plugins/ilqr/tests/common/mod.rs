//! Test-local problems: a linear model `x' = A x + B u` and a quadratic cost, with
//! small dense linear algebra for solving them independently of the optimiser.

#![allow(dead_code)]

use ebpilco_api::model::{FitReport, batch_rows};
use ebpilco_api::{
    Bounds, Cost, CostExpansion, DynamicsModel, Error, Observer, Result, SystemSpec, Tape, Transitions,
};
use serde::{Deserialize, Serialize};

/// A spec with `nx` states `x0…`, `nu` inputs `u0…` and the given bounds.
pub fn spec(nx: usize, bounds: &[Bounds]) -> SystemSpec {
    SystemSpec {
        state_names: (0..nx).map(|i| format!("x{i}")).collect(),
        input_names: (0..bounds.len()).map(|i| format!("u{i}")).collect(),
        dt: 0.1,
        input_bounds: bounds.to_vec(),
        angles: vec![],
        position_velocity: vec![],
        chain: None,
    }
}

/// `x' = A x + B u` with zero variance (`A`: `nx × nx`, `B`: `nx × nu`, row-major).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LinearModel {
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub spec: SystemSpec,
}

/// The rows of the last prediction.
struct LinearTape {
    rows: usize,
}

impl LinearModel {
    fn dims(&self) -> (usize, usize) {
        (self.spec.state_dim(), self.spec.input_dim())
    }

    /// `A x + B u` for one row.
    pub fn step(&self, x: &[f64], u: &[f64]) -> Vec<f64> {
        let (nx, nu) = self.dims();
        (0..nx)
            .map(|i| {
                (0..nx).map(|j| self.a[i * nx + j] * x[j]).sum::<f64>()
                    + (0..nu).map(|j| self.b[i * nu + j] * u[j]).sum::<f64>()
            })
            .collect()
    }
}

#[typetag::serde]
impl DynamicsModel for LinearModel {
    fn fit(
        &mut self,
        _spec: &SystemSpec,
        _data: &Transitions,
        _observer: &mut dyn Observer,
    ) -> Result<FitReport> {
        Ok(FitReport::default())
    }

    fn spec(&self) -> Option<&SystemSpec> {
        Some(&self.spec)
    }

    fn new_tape(&self, _particles: usize) -> Result<Tape> {
        Ok(Box::new(LinearTape { rows: 0 }))
    }

    fn predict(
        &self,
        x: &[f64],
        u: &[f64],
        tape: &mut Tape,
        mean: &mut [f64],
        var: &mut [f64],
    ) -> Result<()> {
        let m = batch_rows(&self.spec, x, u, &[mean, var])?;
        let (nx, nu) = self.dims();
        for p in 0..m {
            let next = self.step(&x[p * nx..(p + 1) * nx], &u[p * nu..(p + 1) * nu]);
            mean[p * nx..(p + 1) * nx].copy_from_slice(&next);
        }
        var.fill(0.0);
        tape.downcast_mut::<LinearTape>()
            .ok_or_else(|| Error::invalid("LinearModel", "foreign tape"))?
            .rows = m;
        Ok(())
    }

    fn backward(
        &self,
        tape: &mut Tape,
        d_mean: &[f64],
        _d_var: &[f64],
        d_x: &mut [f64],
        d_u: &mut [f64],
    ) -> Result<()> {
        let m = tape
            .downcast_ref::<LinearTape>()
            .ok_or_else(|| Error::invalid("LinearModel", "foreign tape"))?
            .rows;
        let (nx, nu) = self.dims();
        for p in 0..m {
            let g = &d_mean[p * nx..(p + 1) * nx];
            for j in 0..nx {
                d_x[p * nx + j] = (0..nx).map(|i| g[i] * self.a[i * nx + j]).sum();
            }
            for j in 0..nu {
                d_u[p * nu + j] = (0..nx).map(|i| g[i] * self.b[i * nu + j]).sum();
            }
        }
        Ok(())
    }

    fn clone_model(&self) -> Box<dyn DynamicsModel> {
        Box::new(self.clone())
    }
}

/// `½ xᵀ Q x + ½ uᵀ R u`, terminal `½ xᵀ Q_f x` (symmetric matrices, row-major).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct QuadraticCost {
    pub q: Vec<f64>,
    pub r: Vec<f64>,
    pub q_final: Vec<f64>,
}

/// `½ zᵀ M z`.
fn form(m: &[f64], z: &[f64]) -> f64 {
    0.5 * dot(z, &mat_vec(m, z))
}

impl QuadraticCost {
    fn dims(&self) -> (usize, usize) {
        (self.q_final.len().isqrt(), self.r.len().isqrt())
    }
}

#[typetag::serde]
impl Cost for QuadraticCost {
    fn bind(&mut self, spec: &SystemSpec) -> Result<()> {
        if self.dims() != (spec.state_dim(), spec.input_dim()) || self.q.len() != self.q_final.len() {
            return Err(Error::invalid(
                "QuadraticCost",
                "matrix sizes do not fit the spec",
            ));
        }
        Ok(())
    }

    fn value(&self, x: &[f64], u: &[f64]) -> f64 {
        form(&self.q, x) + form(&self.r, u)
    }

    fn batch_backward(&self, x: &[f64], u: &[f64], d_c: &[f64], d_x: &mut [f64], d_u: &mut [f64]) {
        let (nx, nu) = self.dims();
        for (p, w) in d_c.iter().enumerate() {
            let gx = mat_vec(&self.q, &x[p * nx..(p + 1) * nx]);
            let gu = mat_vec(&self.r, &u[p * nu..(p + 1) * nu]);
            gx.iter().enumerate().for_each(|(i, g)| d_x[p * nx + i] += w * g);
            gu.iter().enumerate().for_each(|(i, g)| d_u[p * nu + i] += w * g);
        }
    }

    fn expand(&self, x: &[f64], u: &[f64]) -> CostExpansion {
        CostExpansion {
            value: self.value(x, u),
            c_x: mat_vec(&self.q, x),
            c_u: mat_vec(&self.r, u),
            c_xx: self.q.clone(),
            c_uu: self.r.clone(),
            c_ux: vec![0.0; x.len() * u.len()],
        }
    }

    fn terminal(&self, x: &[f64], _nu: usize) -> f64 {
        form(&self.q_final, x)
    }

    fn expand_terminal(&self, x: &[f64], _nu: usize) -> CostExpansion {
        CostExpansion {
            value: self.terminal(x, 0),
            c_x: mat_vec(&self.q_final, x),
            c_u: vec![],
            c_xx: self.q_final.clone(),
            c_uu: vec![],
            c_ux: vec![],
        }
    }

    fn clone_cost(&self) -> Box<dyn Cost> {
        Box::new(self.clone())
    }
}

// ---- dense helpers (row-major), independent of the crate's ----

pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `M z` for square or rectangular `M` with `z.len()` columns.
pub fn mat_vec(m: &[f64], z: &[f64]) -> Vec<f64> {
    m.chunks_exact(z.len()).map(|row| dot(row, z)).collect()
}

/// `A B` for `A`: `r × n`, `B`: `n × m`.
pub fn mat_mul(a: &[f64], b: &[f64], r: usize, n: usize, m: usize) -> Vec<f64> {
    let mut out = vec![0.0; r * m];
    for i in 0..r {
        for j in 0..m {
            out[i * m + j] = (0..n).map(|k| a[i * n + k] * b[k * m + j]).sum();
        }
    }
    out
}

/// `Aᵀ` for `A`: `r × c`.
pub fn transpose(a: &[f64], r: usize, c: usize) -> Vec<f64> {
    let mut out = vec![0.0; r * c];
    for i in 0..r {
        for j in 0..c {
            out[j * r + i] = a[i * c + j];
        }
    }
    out
}

pub fn add(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

/// Inverse of a square matrix by Gauss–Jordan elimination with partial pivoting.
pub fn inverse(a: &[f64], n: usize) -> Vec<f64> {
    let mut m = a.to_vec();
    let mut inv: Vec<f64> = (0..n * n).map(|k| f64::from(u8::from(k / n == k % n))).collect();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| m[i * n + c].abs().total_cmp(&m[j * n + c].abs()))
            .unwrap();
        for k in 0..n {
            m.swap(c * n + k, p * n + k);
            inv.swap(c * n + k, p * n + k);
        }
        let d = m[c * n + c];
        for k in 0..n {
            m[c * n + k] /= d;
            inv[c * n + k] /= d;
        }
        for i in (0..n).filter(|&i| i != c) {
            let f = m[i * n + c];
            for k in 0..n {
                m[i * n + k] -= f * m[c * n + k];
                inv[i * n + k] -= f * inv[c * n + k];
            }
        }
    }
    inv
}

/// A finite-horizon LQR solution.
pub struct Lqr {
    /// `K_t` with `u_t = K_t x_t` (`nu × nx`, row-major).
    pub gains: Vec<Vec<f64>>,
    /// Closed-loop states `x_0 … x_T`.
    pub states: Vec<Vec<f64>>,
    /// Closed-loop inputs `u_t`.
    pub inputs: Vec<Vec<f64>>,
    /// The optimal cost `½ x0ᵀ P_0 x0`.
    pub cost: f64,
}

/// The finite-horizon discrete LQR of `x' = A x + B u` under `cost`: the gains
/// by the Riccati recursion `S = R + BᵀP B`, `K = −S⁻¹ BᵀP A`,
/// `P ← Q + AᵀP A + AᵀP B K` from `P_T = Q_f`, and the closed loop from `x0`.
pub fn lqr(model: &LinearModel, cost: &QuadraticCost, x0: &[f64], steps: usize) -> Lqr {
    let (nx, nu) = (model.spec.state_dim(), model.spec.input_dim());
    let (a, b) = (&model.a, &model.b);
    let (at, bt) = (transpose(a, nx, nx), transpose(b, nx, nu));
    let mut p = cost.q_final.clone();
    let mut gains = vec![Vec::new(); steps];
    for t in (0..steps).rev() {
        let bt_p = mat_mul(&bt, &p, nu, nx, nx);
        let s = add(&cost.r, &mat_mul(&bt_p, b, nu, nx, nu));
        let k: Vec<f64> = mat_mul(&inverse(&s, nu), &mat_mul(&bt_p, a, nu, nx, nx), nu, nu, nx)
            .iter()
            .map(|v| -v)
            .collect();
        let at_p = mat_mul(&at, &p, nx, nx, nx);
        let next = add(
            &add(&cost.q, &mat_mul(&at_p, a, nx, nx, nx)),
            &mat_mul(&mat_mul(&at_p, b, nx, nx, nu), &k, nx, nu, nx),
        );
        // Symmetrise against round-off, as any Riccati implementation should.
        p = (0..nx * nx)
            .map(|i| 0.5 * (next[i] + next[(i % nx) * nx + i / nx]))
            .collect();
        gains[t] = k;
    }
    let optimal = 0.5 * dot(x0, &mat_vec(&p, x0));
    let (mut states, mut inputs) = (vec![x0.to_vec()], Vec::new());
    for k in &gains {
        let u = mat_vec(k, states.last().unwrap());
        states.push(model.step(states.last().unwrap(), &u));
        inputs.push(u);
    }
    Lqr {
        gains,
        states,
        inputs,
        cost: optimal,
    }
}

/// The largest absolute difference between two lists of rows, relative to the
/// largest absolute entry of `want`.
pub fn max_rel_diff(got: &[Vec<f64>], want: &[Vec<f64>]) -> f64 {
    assert_eq!(got.len(), want.len());
    let scale = want
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1e-300);
    got.iter()
        .zip(want)
        .flat_map(|(g, w)| {
            assert_eq!(g.len(), w.len());
            g.iter().zip(w).map(|(a, b)| (a - b).abs())
        })
        .fold(0.0, f64::max)
        / scale
}
