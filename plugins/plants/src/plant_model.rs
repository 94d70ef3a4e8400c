//! [`PlantModel`]: any [`Plant`] as a deterministic [`DynamicsModel`] — the known
//! robot as a model, so "iLQR on the true system" is a config for every plant.

use std::sync::Mutex;

use ebpilco_api::differences::richardson;
use ebpilco_api::model::{FitReport, Linearization, batch_rows};
use ebpilco_api::{DynamicsModel, Error, Observer, Plant, Result, SystemSpec, Tape, Transitions};
use serde::{Deserialize, Serialize};

/// The plant itself as a one-step model: the mean next state is the plant's step from
/// `(x, u)`, the variance is zero, and the Jacobians are Richardson-extrapolated
/// central differences of the plant's step (error O(h⁴), about 1e-9 on the cart-pole
/// ODE). Inputs are saturated as the plant saturates them.
///
/// ```toml
/// [model]
/// type = "PlantModel"
/// [model.plant]          # any plant table, typically the experiment's own [plant]
/// type = "CartPoleOde"
/// ```
///
/// `ebpilco plan CONFIG --true-model` builds it from the config's `[plant]`.
/// Differentiating by differences costs `4 (nx + nu)` plant steps per Jacobian, so it
/// suits planning (one trajectory) far better than particle rollouts.
#[derive(Debug, Serialize, Deserialize)]
#[serde(try_from = "PlantModelTable", into = "PlantModelTable")]
pub struct PlantModel {
    plant: Mutex<Box<dyn Plant>>,
    spec: SystemSpec,
}

/// The config table of a [`PlantModel`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlantModelTable {
    plant: Box<dyn Plant>,
}

impl TryFrom<PlantModelTable> for PlantModel {
    type Error = Error;
    fn try_from(t: PlantModelTable) -> Result<Self> {
        Ok(PlantModel::new(t.plant))
    }
}

impl From<PlantModel> for PlantModelTable {
    fn from(m: PlantModel) -> Self {
        PlantModelTable { plant: m.plant() }
    }
}

impl Clone for PlantModel {
    fn clone(&self) -> Self {
        PlantModel::new(self.plant())
    }
}

/// The rows of the last prediction, for the backward pass.
#[derive(Debug, Default)]
struct RowsTape {
    x: Vec<f64>,
    u: Vec<f64>,
}

impl PlantModel {
    /// The model of `plant`.
    pub fn new(plant: Box<dyn Plant>) -> Self {
        let spec = plant.spec();
        PlantModel {
            plant: Mutex::new(plant),
            spec,
        }
    }

    /// A copy of the wrapped plant.
    pub fn plant(&self) -> Box<dyn Plant> {
        self.lock().clone_plant()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Box<dyn Plant>> {
        // A panic inside a plant step cannot leave it half-updated for the next
        // caller: every use starts with `reset`.
        self.plant.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The plant's next state from `(x, u)`.
    fn step(plant: &mut dyn Plant, x: &[f64], u: &[f64]) -> Result<Vec<f64>> {
        plant.reset(x)?;
        plant.step(u)
    }

    /// Next state and `∂next/∂x` (`nx × nx`), `∂next/∂u` (`nx × nu`), row-major.
    fn jacobians(&self, x: &[f64], u: &[f64]) -> Result<Linearization> {
        let (nx, nu) = (self.spec.state_dim(), self.spec.input_dim());
        let mut plant = self.lock();
        let mean = Self::step(plant.as_mut(), x, u)?;
        let (mut f_x, mut f_u) = (vec![0.0; nx * nx], vec![0.0; nx * nu]);
        let mut failure = None;
        for j in 0..nx + nu {
            let at = if j < nx { x[j] } else { u[j - nx] };
            let column = richardson(
                |h| {
                    let (mut xs, mut us) = (x.to_vec(), u.to_vec());
                    if j < nx {
                        xs[j] += h;
                    } else {
                        us[j - nx] += h;
                    }
                    Self::step(plant.as_mut(), &xs, &us).unwrap_or_else(|e| {
                        failure.get_or_insert(e);
                        vec![f64::NAN; nx]
                    })
                },
                at,
            );
            for (r, d) in column.into_iter().enumerate() {
                if j < nx {
                    f_x[r * nx + j] = d;
                } else {
                    f_u[r * nu + j - nx] = d;
                }
            }
        }
        if let Some(e) = failure {
            return Err(e);
        }
        Ok(Linearization {
            mean,
            var: vec![0.0; nx],
            f_x,
            f_u,
        })
    }
}

#[ebpilco_api::plugin(
    summary = "any plant as a zero-variance model (Jacobians by Richardson differences): iLQR on the known robot",
    example = "type = \"PlantModel\"\n\n[model.plant]\ntype = \"CartPoleOde\"\n"
)]
impl DynamicsModel for PlantModel {
    fn learns_from_data(&self) -> bool {
        false
    }

    /// Nothing to learn; checks that the data fit the plant's shape.
    fn fit(
        &mut self,
        spec: &SystemSpec,
        data: &Transitions,
        _observer: &mut dyn Observer,
    ) -> Result<FitReport> {
        if spec.state_names != self.spec.state_names || spec.input_names != self.spec.input_names {
            return Err(Error::invalid(
                "PlantModel",
                format!(
                    "its plant has states {:?} and inputs {:?}, the experiment's plant {:?} and {:?}",
                    self.spec.state_names, self.spec.input_names, spec.state_names, spec.input_names
                ),
            ));
        }
        data.check(spec)?;
        Ok(FitReport::default())
    }

    fn spec(&self) -> Option<&SystemSpec> {
        Some(&self.spec)
    }

    fn new_tape(&self, _particles: usize) -> Result<Tape> {
        Ok(Box::new(RowsTape::default()))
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
        let (nx, nu) = (self.spec.state_dim(), self.spec.input_dim());
        let mut plant = self.lock();
        for p in 0..m {
            let next = Self::step(plant.as_mut(), &x[p * nx..(p + 1) * nx], &u[p * nu..(p + 1) * nu])?;
            mean[p * nx..(p + 1) * nx].copy_from_slice(&next);
        }
        var.fill(0.0);
        let tape = tape
            .downcast_mut::<RowsTape>()
            .ok_or_else(|| Error::invalid("PlantModel", "the tape is not a PlantModel tape"))?;
        tape.x.clear();
        tape.x.extend_from_slice(x);
        tape.u.clear();
        tape.u.extend_from_slice(u);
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
        let tape = tape
            .downcast_ref::<RowsTape>()
            .ok_or_else(|| Error::invalid("PlantModel", "the tape is not a PlantModel tape"))?;
        let (nx, nu) = (self.spec.state_dim(), self.spec.input_dim());
        let m = tape.x.len() / nx.max(1);
        if d_mean.len() != m * nx || d_x.len() != m * nx || d_u.len() != m * nu {
            return Err(Error::Dimension {
                what: "PlantModel backward".into(),
                expected: m * nx,
                got: d_mean.len(),
            });
        }
        for p in 0..m {
            let lin = self.jacobians(&tape.x[p * nx..(p + 1) * nx], &tape.u[p * nu..(p + 1) * nu])?;
            let g = &d_mean[p * nx..(p + 1) * nx];
            for j in 0..nx {
                d_x[p * nx + j] = (0..nx).map(|r| g[r] * lin.f_x[r * nx + j]).sum();
            }
            for j in 0..nu {
                d_u[p * nu + j] = (0..nx).map(|r| g[r] * lin.f_u[r * nu + j]).sum();
            }
        }
        Ok(())
    }

    fn linearize(&self, x: &[f64], u: &[f64]) -> Result<Linearization> {
        self.spec.check_state("state of PlantModel::linearize", x)?;
        ebpilco_api::error::check_vector("input of PlantModel::linearize", u, self.spec.input_dim())?;
        self.jacobians(x, u)
    }

    fn clone_model(&self) -> Box<dyn DynamicsModel> {
        Box::new(self.clone())
    }
}
