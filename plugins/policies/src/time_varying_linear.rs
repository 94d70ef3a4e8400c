//! The time-varying linear controller of an iLQR plan.

use ebpilco_api::squash::squash;
use ebpilco_api::{Bounds, Error, Plan, PluginInfo, Policy, Result, register_plugin};
use serde::{Deserialize, Serialize};

/// `u_t = s(v*_t + K_t (x_t − x*_t))`: the paper's feedback compensation around an
/// iLQR plan, with the optimiser's tanh squashing `s` (or clamping into the bounds
/// when the plan was made without squashing). Beyond the plan's horizon the last
/// step's law is held.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeVaryingLinear {
    /// Nominal states `x*_t`.
    pub states: Vec<Vec<f64>>,
    /// Nominal raw inputs `v*_t`.
    pub raw_inputs: Vec<Vec<f64>>,
    /// Gains `K_t`, `nu × nx` row-major.
    pub gains: Vec<Vec<f64>>,
    /// Input bounds.
    pub bounds: Vec<Bounds>,
    /// Whether raw inputs are squashed by tanh (else clamped).
    pub squash: bool,
}

impl TimeVaryingLinear {
    /// The controller of `plan` for inputs within `bounds`.
    pub fn from_plan(plan: &Plan, bounds: &[Bounds], squash: bool) -> Result<Self> {
        let steps = plan.steps();
        if steps == 0
            || plan.raw_inputs.len() != steps
            || plan.gains.len() != steps
            || plan.states.len() < steps
        {
            return Err(Error::invalid(
                "TimeVaryingLinear",
                "the plan has inconsistent lengths or no steps",
            ));
        }
        Ok(TimeVaryingLinear {
            states: plan.states[..steps].to_vec(),
            raw_inputs: plan.raw_inputs.clone(),
            gains: plan.gains.clone(),
            bounds: bounds.to_vec(),
            squash,
        })
    }

    /// The raw input `v*_t + K_t (x − x*_t)` before squashing.
    pub fn raw(&self, x: &[f64], t: usize, v: &mut [f64]) -> Result<()> {
        let t = t.min(self.raw_inputs.len() - 1);
        let (xs, k) = (&self.states[t], &self.gains[t]);
        let (nx, nu) = (xs.len(), v.len());
        ebpilco_api::error::check_vector("TimeVaryingLinear state", x, nx)?;
        if nu != self.raw_inputs[t].len() || k.len() != nu * nx {
            return Err(Error::Dimension {
                what: "TimeVaryingLinear input".into(),
                expected: self.raw_inputs[t].len(),
                got: nu,
            });
        }
        for i in 0..nu {
            v[i] = self.raw_inputs[t][i] + (0..nx).map(|j| k[i * nx + j] * (x[j] - xs[j])).sum::<f64>();
        }
        Ok(())
    }
}

#[typetag::serde]
impl Policy for TimeVaryingLinear {
    fn act(&self, x: &[f64], t: usize, u: &mut [f64]) -> Result<()> {
        self.raw(x, t, u)?;
        for (ui, b) in u.iter_mut().zip(&self.bounds) {
            *ui = if self.squash { squash(*ui, b) } else { b.clamp(*ui) };
        }
        Ok(())
    }

    fn clone_policy(&self) -> Box<dyn Policy> {
        Box::new(self.clone())
    }
}

register_plugin!(PluginInfo {
    kind: "policy",
    name: "TimeVaryingLinear",
    summary: "u_t = s(v*_t + K_t (x_t − x*_t)): an iLQR plan with feedback compensation",
    example: "type = \"TimeVaryingLinear\"\nstates = [[0.0, 0.0]]\nraw_inputs = [[1.0]]\ngains = [[-1.0, -0.5]]\nbounds = [{ lower = -2.0, upper = 2.0 }]\nsquash = true\n",
});

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feedback_law_and_squashing() {
        let p = TimeVaryingLinear {
            states: vec![vec![0.0, 0.0], vec![1.0, 0.0]],
            raw_inputs: vec![vec![1.0], vec![-1.0]],
            gains: vec![vec![-1.0, -0.5], vec![2.0, 0.0]],
            bounds: vec![Bounds::symmetric(2.0)],
            squash: true,
        };
        let mut u = [0.0];
        p.act(&[0.2, 0.4], 0, &mut u).unwrap();
        assert!((u[0] - 2.0 * (0.6f64 / 2.0).tanh()).abs() < 1e-15); // v = 1 − 0.2 − 0.2
        p.act(&[1.5, 0.0], 7, &mut u).unwrap(); // held: v = −1 + 2·0.5 = 0
        assert!(u[0].abs() < 1e-15);
        assert!(p.act(&[0.0], 0, &mut u).is_err());
    }
}
