//! [`CartPoleOde`] as a [`DynamicsModel`]: the known model, deterministic (zero
//! variance) with exact Jacobians, so "iLQR on the true model" is a config.

use ebpilco_api::model::{FitReport, Linearization, batch_rows};
use ebpilco_api::{DynamicsModel, Error, Observer, Result, SystemSpec, Tape, Transitions};

use crate::CartPoleOde;

/// The rows of the last prediction, for the backward pass.
#[derive(Debug)]
struct OdeTape {
    m: usize,
    x: Vec<[f64; 4]>,
    u: Vec<f64>,
}

impl CartPoleOde {
    /// The force as the plant applies it, and `∂applied/∂u` (0 where saturated).
    fn applied_force(&self, u: f64) -> (f64, f64) {
        let max = self.params().max_force;
        if u.abs() > max {
            (u.clamp(-max, max), 0.0)
        } else {
            (u, 1.0)
        }
    }
}

#[ebpilco_api::plugin(
    summary = "the cart-pole's own equations as a model: zero variance, exact Jacobians (iLQR on the true model)",
    example = "type = \"CartPoleOde\"\n"
)]
impl DynamicsModel for CartPoleOde {
    fn learns_from_data(&self) -> bool {
        false
    }

    /// Nothing to learn; checks that the data fit the cart-pole's shape.
    fn fit(
        &mut self,
        spec: &SystemSpec,
        data: &Transitions,
        _observer: &mut dyn Observer,
    ) -> Result<FitReport> {
        if spec.state_dim() != 4 || spec.input_dim() != 1 {
            return Err(Error::invalid(
                "CartPoleOde model",
                format!(
                    "the plant has {} states and {} inputs, the cart-pole 4 and 1",
                    spec.state_dim(),
                    spec.input_dim()
                ),
            ));
        }
        data.check(spec)?;
        Ok(FitReport::default())
    }

    fn spec(&self) -> Option<&SystemSpec> {
        Some(self.spec_ref())
    }

    fn new_tape(&self, particles: usize) -> Result<Tape> {
        Ok(Box::new(OdeTape {
            m: 0,
            x: vec![[0.0; 4]; particles],
            u: vec![0.0; particles],
        }))
    }

    fn predict(
        &self,
        x: &[f64],
        u: &[f64],
        tape: &mut Tape,
        mean: &mut [f64],
        var: &mut [f64],
    ) -> Result<()> {
        let m = batch_rows(self.spec_ref(), x, u, &[mean, var])?;
        let t = tape
            .downcast_mut::<OdeTape>()
            .ok_or_else(|| Error::invalid("CartPoleOde model", "foreign tape"))?;
        if m > t.x.len() {
            return Err(Error::invalid(
                "CartPoleOde model",
                format!("{m} rows do not fit a tape for {}", t.x.len()),
            ));
        }
        t.m = m;
        for p in 0..m {
            let xp: [f64; 4] = std::array::from_fn(|i| x[4 * p + i]);
            let next = self.flow(&xp, self.applied_force(u[p]).0);
            mean[4 * p..4 * p + 4].copy_from_slice(&next);
            var[4 * p..4 * p + 4].fill(0.0);
            t.x[p] = xp;
            t.u[p] = u[p];
        }
        Ok(())
    }

    fn backward(
        &self,
        tape: &mut Tape,
        d_mean: &[f64],
        d_var: &[f64],
        d_x: &mut [f64],
        d_u: &mut [f64],
    ) -> Result<()> {
        let t = tape
            .downcast_mut::<OdeTape>()
            .ok_or_else(|| Error::invalid("CartPoleOde model", "foreign tape"))?;
        let m = t.m;
        for (what, len, want) in [
            ("d_mean", d_mean.len(), 4 * m),
            ("d_var", d_var.len(), 4 * m),
            ("d_x", d_x.len(), 4 * m),
            ("d_u", d_u.len(), m),
        ] {
            if len != want {
                return Err(Error::Dimension {
                    what: format!("backward {what}"),
                    expected: want,
                    got: len,
                });
            }
        }
        for p in 0..m {
            let (force, gate) = self.applied_force(t.u[p]);
            let (_, f_x, f_u) = self.jacobians(&t.x[p], force);
            let g = &d_mean[4 * p..4 * p + 4];
            for j in 0..4 {
                d_x[4 * p + j] = (0..4).map(|i| g[i] * f_x[i][j]).sum();
            }
            d_u[p] = gate * (0..4).map(|i| g[i] * f_u[i]).sum::<f64>();
        }
        Ok(())
    }

    fn linearize(&self, x: &[f64], u: &[f64]) -> Result<Linearization> {
        ebpilco_api::error::check_vector("state of linearize", x, 4)?;
        ebpilco_api::error::check_vector("input of linearize", u, 1)?;
        let (force, gate) = self.applied_force(u[0]);
        let (mean, f_x, f_u) = self.jacobians(&std::array::from_fn(|i| x[i]), force);
        Ok(Linearization {
            mean: mean.to_vec(),
            var: vec![0.0; 4],
            f_x: f_x.iter().flatten().copied().collect(),
            f_u: f_u.iter().map(|v| v * gate).collect(),
        })
    }

    fn clone_model(&self) -> Box<dyn DynamicsModel> {
        Box::new(self.clone())
    }
}
