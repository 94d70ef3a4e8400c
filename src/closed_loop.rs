//! A learned policy's closed loop at one state, linearised: does the policy hold a
//! goal, or only pass through it?
//!
//! With `x* ` the state (a goal such as upright), `u* = π(x*)`, the policy's gains
//! `K = ∂π/∂x` and a one-step map's Jacobians `A = ∂f/∂x`, `B = ∂f/∂u` at `(x*, u*)`,
//! deviations evolve as `δx_{t+1} ≈ (A + B K) δx_t`. An eigenvalue of modulus above 1
//! is a mode that grows: a balance that drifts away however accurately it was
//! reached, and that measurement noise keeps exciting. The map is the plant (a
//! [`ebpilco_plants::PlantModel`], Jacobians by Richardson differences) and,
//! where a trial kept it, the fitted model, so one can tell whether the model saw
//! what the plant does.

use anyhow::{Context, Result, bail};
use ebpilco_api::differences::richardson;
use ebpilco_api::{DynamicsModel, Policy};
use nalgebra::DMatrix;
use serde::Serialize;

/// The eigenvalues of one linearised closed loop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spectrum {
    /// Moduli of the eigenvalues of `A + B K`, largest first.
    pub moduli: Vec<f64>,
    /// The largest modulus: above 1, a deviation grows by that factor per time step.
    pub radius: f64,
}

/// The closed loop of a policy at one state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClosedLoop {
    /// The state `x*` linearised at.
    pub state: Vec<f64>,
    /// The time step a time-varying policy was evaluated at (none for a stationary
    /// policy, which is the same at every step).
    pub step: Option<usize>,
    /// The policy's input there, `π(x*)`.
    pub input: Vec<f64>,
    /// The policy's gains `∂π/∂x`, `nu × nx` row-major.
    pub gains: Vec<f64>,
    /// The closed loop on the plant.
    pub plant: Spectrum,
    /// The closed loop on the trial's fitted model (its mean map), where there is one.
    pub model: Option<Spectrum>,
}

/// Linearises `policy` (at time step `t`) at `state` on `plant` and, if given, `model`.
pub fn closed_loop(
    policy: &dyn Policy,
    t: usize,
    state: &[f64],
    plant: &dyn DynamicsModel,
    model: Option<&dyn DynamicsModel>,
) -> Result<ClosedLoop> {
    let spec = plant.spec().context("the plant model has no spec")?;
    let (nx, nu) = (spec.state_dim(), spec.input_dim());
    if state.len() != nx {
        bail!(
            "--linearize-at: {} values for the plant's {nx} states {:?}",
            state.len(),
            spec.state_names
        );
    }
    if let Some(v) = state.iter().find(|v| !v.is_finite()) {
        bail!("--linearize-at: every value must be a finite number, got {v}");
    }
    let mut input = vec![0.0; nu];
    policy.act(state, t, &mut input)?;
    let gains = policy_gains(policy, t, state, nu)?;
    let spectrum = |m: &dyn DynamicsModel| -> Result<Spectrum> {
        let lin = m.linearize(state, &input)?;
        let mut a = DMatrix::from_row_slice(nx, nx, &lin.f_x);
        let b = DMatrix::from_row_slice(nx, nu, &lin.f_u);
        a += &b * DMatrix::from_row_slice(nu, nx, &gains);
        eigenvalue_moduli(a)
    };
    Ok(ClosedLoop {
        state: state.to_vec(),
        step: policy.time_varying().then_some(t),
        plant: spectrum(plant)?,
        model: model.map(spectrum).transpose()?,
        input,
        gains,
    })
}

/// `∂π/∂x` by Richardson-extrapolated central differences, `nu × nx` row-major.
fn policy_gains(policy: &dyn Policy, t: usize, x: &[f64], nu: usize) -> Result<Vec<f64>> {
    let nx = x.len();
    let mut gains = vec![0.0; nu * nx];
    let mut failure = None;
    for j in 0..nx {
        let column = richardson(
            |h| {
                let mut xs = x.to_vec();
                xs[j] += h;
                let mut u = vec![f64::NAN; nu];
                if let Err(e) = policy.act(&xs, t, &mut u) {
                    failure.get_or_insert(e);
                }
                u
            },
            x[j],
        );
        for (k, d) in column.into_iter().enumerate() {
            gains[k * nx + j] = d;
        }
    }
    if let Some(e) = failure {
        return Err(e.into());
    }
    Ok(gains)
}

/// The eigenvalues' moduli of a square matrix, largest first.
fn eigenvalue_moduli(m: DMatrix<f64>) -> Result<Spectrum> {
    if m.iter().any(|v| !v.is_finite()) {
        bail!("the linearised closed loop has non-finite entries");
    }
    let schur = nalgebra::linalg::Schur::try_new(m, 1e-14, 10_000)
        .context("the closed loop's eigenvalues did not converge")?;
    let mut moduli: Vec<f64> = schur.complex_eigenvalues().iter().map(|z| z.norm()).collect();
    moduli.sort_by(|a, b| b.total_cmp(a));
    Ok(Spectrum {
        radius: moduli.first().copied().unwrap_or(0.0),
        moduli,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moduli_of_a_rotation_and_a_scaling() {
        // A rotation by 0.3 rad scaled by 1.1 (a complex pair of modulus 1.1) beside 0.5.
        let (c, s) = (1.1 * 0.3f64.cos(), 1.1 * 0.3f64.sin());
        let m = DMatrix::from_row_slice(3, 3, &[c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 0.5]);
        let sp = eigenvalue_moduli(m).unwrap();
        assert!((sp.moduli[0] - 1.1).abs() < 1e-12 && (sp.moduli[1] - 1.1).abs() < 1e-12);
        assert!((sp.moduli[2] - 0.5).abs() < 1e-12);
        assert_eq!(sp.radius, sp.moduli[0]);
        assert!(eigenvalue_moduli(DMatrix::from_element(2, 2, f64::NAN)).is_err());
    }
}
