//! Trajectories and the forward rollout on the model's mean.

use ebpilco_api::{Cost, DynamicsModel, Result, Tape};

use crate::linalg::all_finite;
use crate::squash::InputMaps;

/// States `x_0 … x_T`, raw inputs `v_t`, applied inputs `u_t = s(v_t)` (flat,
/// row-major) and the total cost `J`.
#[derive(Debug, Clone)]
pub(crate) struct Trajectory {
    nx: usize,
    nu: usize,
    /// `(T + 1) × nx`.
    pub x: Vec<f64>,
    /// `T × nu`.
    pub v: Vec<f64>,
    /// `T × nu`.
    pub u: Vec<f64>,
    /// `J`, or infinity when the rollout left the finite numbers.
    pub cost: f64,
}

impl Trajectory {
    /// Buffers for `steps` steps.
    pub(crate) fn new(nx: usize, nu: usize, steps: usize) -> Self {
        Trajectory {
            nx,
            nu,
            x: vec![0.0; (steps + 1) * nx],
            v: vec![0.0; steps * nu],
            u: vec![0.0; steps * nu],
            cost: f64::INFINITY,
        }
    }

    /// Number of steps `T`.
    pub(crate) fn steps(&self) -> usize {
        self.v.len() / self.nu.max(1)
    }

    /// `x_t`.
    pub(crate) fn state(&self, t: usize) -> &[f64] {
        &self.x[t * self.nx..(t + 1) * self.nx]
    }

    /// `v_t`.
    pub(crate) fn raw(&self, t: usize) -> &[f64] {
        &self.v[t * self.nu..(t + 1) * self.nu]
    }

    /// `u_t`.
    pub(crate) fn applied(&self, t: usize) -> &[f64] {
        &self.u[t * self.nu..(t + 1) * self.nu]
    }
}

/// What a rollout needs besides the trajectory: the problem and a prediction tape.
pub(crate) struct Rollout<'a> {
    /// The dynamics (its mean is used).
    pub model: &'a dyn DynamicsModel,
    /// The running and terminal cost on applied inputs.
    pub cost: &'a dyn Cost,
    /// `s` per input.
    pub maps: &'a InputMaps,
    /// Diagonal of `R`, the raw-input cost.
    pub r: &'a [f64],
    /// A one-row tape, reused by every prediction.
    pub tape: Tape,
    /// The variance output of `predict`, unused.
    pub var: Vec<f64>,
}

impl Rollout<'_> {
    /// Rolls the model's mean out from `x0` into `out`, with the raw input of each step
    /// chosen by `raw(t, x̂_t, v̂_t)`, and returns (and stores) the total cost
    /// `J = Σ c(x̂_t, û_t) + ½ Σ v̂_tᵀ R v̂_t + c_f(x̂_T)`.
    ///
    /// A rollout whose states or costs stop being finite (a step too bold for the
    /// model) is not an error: it ends early with `J = ∞`, which no line search
    /// accepts. Errors returned by the model propagate.
    pub(crate) fn run(
        &mut self,
        x0: &[f64],
        out: &mut Trajectory,
        mut raw: impl FnMut(usize, &[f64], &mut [f64]),
    ) -> Result<f64> {
        let (nx, nu) = (out.nx, out.nu);
        out.x[..nx].copy_from_slice(x0);
        out.cost = f64::INFINITY;
        let mut total = 0.0;
        for t in 0..out.steps() {
            let (done, ahead) = out.x.split_at_mut((t + 1) * nx);
            let x = &done[t * nx..];
            let v = &mut out.v[t * nu..(t + 1) * nu];
            let u = &mut out.u[t * nu..(t + 1) * nu];
            raw(t, x, v);
            self.maps.apply(v, u);
            let raw_cost: f64 = v.iter().zip(self.r).map(|(vi, ri)| ri * vi * vi).sum();
            total += self.cost.value(x, u) + 0.5 * raw_cost;
            if !all_finite(u) || !total.is_finite() {
                return Ok(f64::INFINITY);
            }
            let next = &mut ahead[..nx];
            self.model.predict(x, u, &mut self.tape, next, &mut self.var)?;
            if !all_finite(next) {
                return Ok(f64::INFINITY);
            }
        }
        total += self.cost.terminal(out.state(out.steps()), nu);
        if !total.is_finite() {
            return Ok(f64::INFINITY);
        }
        out.cost = total;
        Ok(total)
    }
}
