//! The local model iLQR works with: dynamics Jacobians and cost expansions along the
//! nominal trajectory, in terms of the raw inputs `v` (the chain rule through the
//! squashing `u = s(v)` of the paper's *Input Constraints*).

use ebpilco_api::error::check_vector;
use ebpilco_api::{Cost, CostExpansion, DynamicsModel, Error, Result};

use crate::forward::Trajectory;
use crate::linalg::all_finite;
use crate::squash::InputMaps;

/// Per-step derivatives along a trajectory (row-major, one block per step), plus the
/// terminal cost's.
#[derive(Debug, Clone)]
pub(crate) struct Expansion {
    nx: usize,
    nu: usize,
    /// `f_x` (`nx × nx`) per step.
    pub f_x: Vec<f64>,
    /// `f_v = f_u diag(s')` (`nx × nu`) per step.
    pub f_v: Vec<f64>,
    /// `c_x` (`nx`) per step.
    pub c_x: Vec<f64>,
    /// `c_v = s' ∘ c_u + R v` (`nu`) per step.
    pub c_v: Vec<f64>,
    /// `c_xx` (`nx × nx`) per step.
    pub c_xx: Vec<f64>,
    /// `c_vv = diag(s') c_uu diag(s') + diag(s'' ∘ c_u) + R` (`nu × nu`) per step.
    pub c_vv: Vec<f64>,
    /// `c_vx = diag(s') c_ux` (`nu × nx`) per step.
    pub c_vx: Vec<f64>,
    /// Gradient of the terminal cost (`nx`).
    pub terminal_x: Vec<f64>,
    /// Hessian of the terminal cost (`nx × nx`).
    pub terminal_xx: Vec<f64>,
}

impl Expansion {
    /// Buffers for `steps` steps.
    pub(crate) fn new(nx: usize, nu: usize, steps: usize) -> Self {
        Expansion {
            nx,
            nu,
            f_x: vec![0.0; steps * nx * nx],
            f_v: vec![0.0; steps * nx * nu],
            c_x: vec![0.0; steps * nx],
            c_v: vec![0.0; steps * nu],
            c_xx: vec![0.0; steps * nx * nx],
            c_vv: vec![0.0; steps * nu * nu],
            c_vx: vec![0.0; steps * nu * nx],
            terminal_x: vec![0.0; nx],
            terminal_xx: vec![0.0; nx * nx],
        }
    }

    /// Linearises `model` and expands `cost` at every step of `traj`.
    ///
    /// Errors from the model propagate; non-finite or mis-shaped derivatives are
    /// errors too (the backward pass cannot recover from them).
    pub(crate) fn update(
        &mut self,
        model: &dyn DynamicsModel,
        cost: &dyn Cost,
        maps: &InputMaps,
        r: &[f64],
        traj: &Trajectory,
    ) -> Result<()> {
        let (nx, nu) = (self.nx, self.nu);
        for t in 0..traj.steps() {
            let (x, v, u) = (traj.state(t), traj.raw(t), traj.applied(t));
            let lin = model.linearize(x, u)?;
            check(&lin.f_x, nx * nx, || format!("f_x of the model at step {t}"))?;
            check(&lin.f_u, nx * nu, || format!("f_u of the model at step {t}"))?;
            let e = cost.expand(x, u);
            check_expansion(&e, nx, nu, t)?;

            self.f_x[t * nx * nx..(t + 1) * nx * nx].copy_from_slice(&lin.f_x);
            self.c_x[t * nx..(t + 1) * nx].copy_from_slice(&e.c_x);
            self.c_xx[t * nx * nx..(t + 1) * nx * nx].copy_from_slice(&e.c_xx);
            let f_v = &mut self.f_v[t * nx * nu..(t + 1) * nx * nu];
            let c_v = &mut self.c_v[t * nu..(t + 1) * nu];
            let c_vv = &mut self.c_vv[t * nu * nu..(t + 1) * nu * nu];
            let c_vx = &mut self.c_vx[t * nu * nx..(t + 1) * nu * nx];
            // s' and s'' of each input; s'' only enters through the diagonal.
            for a in 0..nu {
                let (_, da, dda) = maps.eval(a, v[a]);
                for i in 0..nx {
                    f_v[i * nu + a] = lin.f_u[i * nu + a] * da;
                }
                c_v[a] = da * e.c_u[a] + r[a] * v[a];
                for j in 0..nx {
                    c_vx[a * nx + j] = da * e.c_ux[a * nx + j];
                }
                for b in 0..nu {
                    let (_, db, _) = maps.eval(b, v[b]);
                    c_vv[a * nu + b] = da * e.c_uu[a * nu + b] * db;
                }
                c_vv[a * nu + a] += dda * e.c_u[a] + r[a];
            }
        }
        let e = cost.expand_terminal(traj.state(traj.steps()), nu);
        check(&e.c_x, nx, || "gradient of the terminal cost".into())?;
        check(&e.c_xx, nx * nx, || "Hessian of the terminal cost".into())?;
        self.terminal_x.copy_from_slice(&e.c_x);
        self.terminal_xx.copy_from_slice(&e.c_xx);
        Ok(())
    }
}

/// `values` must have `len` entries, all finite. The name of what failed is built
/// only on failure, so the per-step checks allocate nothing.
fn check(values: &[f64], len: usize, what: impl FnOnce() -> String) -> Result<()> {
    if values.len() == len && all_finite(values) {
        return Ok(());
    }
    check_vector(&what(), values, len)
}

/// Shapes and finiteness of a running-cost expansion.
fn check_expansion(e: &CostExpansion, nx: usize, nu: usize, t: usize) -> Result<()> {
    for (what, values, len) in [
        ("c_x", &e.c_x, nx),
        ("c_u", &e.c_u, nu),
        ("c_xx", &e.c_xx, nx * nx),
        ("c_uu", &e.c_uu, nu * nu),
        ("c_ux", &e.c_ux, nu * nx),
    ] {
        check(values, len, || format!("{what} of the cost at step {t}"))?;
    }
    if !e.value.is_finite() {
        return Err(Error::NotFinite {
            what: format!("cost at step {t}"),
            index: 0,
            value: e.value,
        });
    }
    Ok(())
}
