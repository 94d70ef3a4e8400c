//! The time-varying linear controller of an iLQR plan.

use ebpilco_api::squash::Squashing;
use ebpilco_api::{Bounds, Dropout, Error, Plan, Policy, Result, Tape};
use serde::{Deserialize, Serialize};

/// `u_t = s(v*_t + K_t (x_t − x*_t))`: the paper's feedback compensation around an
/// iLQR plan, with the optimiser's tanh squashing `s` (or clamping into the bounds
/// when the plan was made without squashing). Beyond the plan's horizon the last
/// step's law is held.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TimeVaryingLinearFields")]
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

/// The controller as read from a policy file, checked ([`TimeVaryingLinear::check`])
/// before use: an edited `policy.json` is refused on load, not by a panic when it acts.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TimeVaryingLinearFields {
    states: Vec<Vec<f64>>,
    raw_inputs: Vec<Vec<f64>>,
    gains: Vec<Vec<f64>>,
    bounds: Vec<Bounds>,
    squash: bool,
}

impl TryFrom<TimeVaryingLinearFields> for TimeVaryingLinear {
    type Error = Error;

    fn try_from(f: TimeVaryingLinearFields) -> Result<Self> {
        let policy = TimeVaryingLinear {
            states: f.states,
            raw_inputs: f.raw_inputs,
            gains: f.gains,
            bounds: f.bounds,
            squash: f.squash,
        };
        policy.check()?;
        Ok(policy)
    }
}

impl TimeVaryingLinear {
    /// The lengths agree: `T ≥ 1` steps of `nx` states, `nu` raw inputs and `nu × nx`
    /// gains, `nu` valid bounds, every number finite.
    pub fn check(&self) -> Result<()> {
        let steps = self.raw_inputs.len();
        let nx = self.states.first().map_or(0, Vec::len);
        let nu = self.bounds.len();
        if steps == 0 || nx == 0 || nu == 0 || self.states.len() != steps || self.gains.len() != steps {
            return Err(Error::invalid(
                "TimeVaryingLinear",
                format!(
                    "needs as many states as raw inputs and gains (at least one step, one state, one input), got {} states, {} raw inputs, {} gains, {} bounds",
                    self.states.len(),
                    steps,
                    self.gains.len(),
                    nu
                ),
            ));
        }
        for (k, b) in self.bounds.iter().enumerate() {
            b.check(&format!("TimeVaryingLinear `bounds[{k}]`"))?;
        }
        for t in 0..steps {
            ebpilco_api::error::check_vector(
                &format!("TimeVaryingLinear `states[{t}]`"),
                &self.states[t],
                nx,
            )?;
            ebpilco_api::error::check_vector(
                &format!("TimeVaryingLinear `raw_inputs[{t}]`"),
                &self.raw_inputs[t],
                nu,
            )?;
            ebpilco_api::error::check_vector(
                &format!("TimeVaryingLinear `gains[{t}]`"),
                &self.gains[t],
                nu * nx,
            )?;
        }
        Ok(())
    }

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
        let policy = TimeVaryingLinear {
            states: plan.states[..steps].to_vec(),
            raw_inputs: plan.raw_inputs.clone(),
            gains: plan.gains.clone(),
            bounds: bounds.to_vec(),
            squash,
        };
        policy.check()?;
        Ok(policy)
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

/// Buffers of a batched evaluation: the step and `∂u/∂v` per particle and input.
#[derive(Debug)]
struct TvlTape {
    t: usize,
    m: usize,
    slope: Vec<f64>,
}

impl TimeVaryingLinear {
    /// The applied input for raw input `v` and its derivative `∂u/∂v`.
    fn output(&self, v: f64, b: &Bounds) -> (f64, f64) {
        if self.squash {
            let (s, ds, _) = Squashing::from_bounds(b).derivatives(v);
            (s, ds)
        } else if v < b.lower || v > b.upper {
            (b.clamp(v), 0.0)
        } else {
            (v, 1.0)
        }
    }
}

/// Trainable parameters: the nominal raw inputs `v*_t` (so the kit can check the
/// gradient; pretraining and MC-PILCO use the RBF policy).
#[ebpilco_api::plugin(
    summary = "u_t = s(v*_t + K_t (x_t − x*_t)): an iLQR plan with feedback compensation",
    example = "type = \"TimeVaryingLinear\"\nstates = [[0.0, 0.0]]\nraw_inputs = [[1.0]]\ngains = [[-1.0, -0.5]]\nbounds = [{ lower = -2.0, upper = 2.0 }]\nsquash = true\n"
)]
impl Policy for TimeVaryingLinear {
    fn act(&self, x: &[f64], t: usize, u: &mut [f64]) -> Result<()> {
        self.raw(x, t, u)?;
        for (ui, b) in u.iter_mut().zip(&self.bounds) {
            *ui = self.output(*ui, b).0;
        }
        Ok(())
    }

    fn time_varying(&self) -> bool {
        true
    }

    fn parameters(&self) -> Vec<f64> {
        self.raw_inputs.concat()
    }

    fn set_parameters(&mut self, theta: &[f64]) -> Result<()> {
        let nu = self.bounds.len();
        if theta.len() != self.raw_inputs.len() * nu {
            return Err(Error::Dimension {
                what: "TimeVaryingLinear parameters".into(),
                expected: self.raw_inputs.len() * nu,
                got: theta.len(),
            });
        }
        for (row, chunk) in self.raw_inputs.iter_mut().zip(theta.chunks(nu)) {
            row.copy_from_slice(chunk);
        }
        Ok(())
    }

    fn new_tape(&self, particles: usize) -> Result<Tape> {
        Ok(Box::new(TvlTape {
            t: 0,
            m: 0,
            slope: vec![0.0; particles * self.bounds.len()],
        }))
    }

    fn act_batch(
        &self,
        x: &[f64],
        t: usize,
        _dropout: Option<Dropout<'_>>,
        tape: &mut Tape,
        u: &mut [f64],
    ) -> Result<()> {
        let tp = tape
            .downcast_mut::<TvlTape>()
            .ok_or_else(|| Error::invalid("TimeVaryingLinear", "foreign tape"))?;
        let (nu, nx) = (self.bounds.len(), self.states[0].len());
        let m = x.len() / nx;
        if x.len() != m * nx || u.len() != m * nu || m * nu > tp.slope.len() {
            return Err(Error::invalid(
                "TimeVaryingLinear::act_batch",
                "batch shapes do not match the tape",
            ));
        }
        (tp.t, tp.m) = (t.min(self.raw_inputs.len() - 1), m);
        for q in 0..m {
            self.raw(&x[q * nx..(q + 1) * nx], t, &mut u[q * nu..(q + 1) * nu])?;
            for k in 0..nu {
                let (out, slope) = self.output(u[q * nu + k], &self.bounds[k]);
                u[q * nu + k] = out;
                tp.slope[q * nu + k] = slope;
            }
        }
        Ok(())
    }

    fn backward(&self, tape: &mut Tape, d_u: &[f64], d_x: &mut [f64], d_theta: &mut [f64]) -> Result<()> {
        let tp = tape
            .downcast_mut::<TvlTape>()
            .ok_or_else(|| Error::invalid("TimeVaryingLinear", "foreign tape"))?;
        let (nu, nx, t) = (self.bounds.len(), self.states[0].len(), tp.t);
        if d_u.len() != tp.m * nu || d_x.len() != tp.m * nx || d_theta.len() != self.raw_inputs.len() * nu {
            return Err(Error::invalid(
                "TimeVaryingLinear::backward",
                "slice lengths do not match the last act_batch",
            ));
        }
        let k = &self.gains[t];
        for q in 0..tp.m {
            for i in 0..nu {
                let dv = d_u[q * nu + i] * tp.slope[q * nu + i];
                d_theta[t * nu + i] += dv;
                for j in 0..nx {
                    d_x[q * nx + j] += k[i * nx + j] * dv;
                }
            }
        }
        Ok(())
    }

    fn clone_policy(&self) -> Box<dyn Policy> {
        Box::new(self.clone())
    }
}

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
