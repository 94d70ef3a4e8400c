//! The full-state GP model: one GP per state entry.

use ebpilco_api::model::FitReport;
use ebpilco_api::{DynamicsModel, Observer, Result, SystemSpec, Tape, Transitions};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::config::GpConfig;
use crate::ensemble::{Ensemble, delta_name, deserialize_model, serialize_model};
use crate::model_common::{begin_backward, fitted, new_tape, predict_latents};

const NAME: &str = "FullStateGp";

/// One GP per state entry predicting its change over a sample time (the paper's
/// eq. (delta-posterior)): `x' = x + Δ`, `Δ_i ~ GP_i`, independent. Works for any
/// plant, mechanical or not.
#[derive(Debug, Clone, Default)]
pub struct FullStateGp {
    /// Settings.
    pub config: GpConfig,
    fitted: Option<Ensemble>,
}

impl FullStateGp {
    /// An unfitted model.
    pub fn new(config: GpConfig) -> Result<Self> {
        config.check()?;
        Ok(FullStateGp { config, fitted: None })
    }

    /// The fitted GPs (one per state), if fitted.
    pub fn ensemble(&self) -> Option<&Ensemble> {
        self.fitted.as_ref()
    }
}

impl Serialize for FullStateGp {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        serialize_model(&self.config, self.fitted.as_ref(), s)
    }
}

impl<'de> Deserialize<'de> for FullStateGp {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let expected = |spec: &SystemSpec| -> ebpilco_api::Result<Vec<String>> {
            Ok((0..spec.state_dim()).map(|i| delta_name(spec, i)).collect())
        };
        let (config, fitted) = deserialize_model(d, &expected)?;
        Ok(FullStateGp { config, fitted })
    }
}

#[ebpilco_api::plugin(
    summary = "one SE-ARD (+ optional polynomial part) GP per state entry predicting its change (any plant)",
    example = "type = \"FullStateGp\"\nlengthscales = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n"
)]
impl DynamicsModel for FullStateGp {
    fn fit(
        &mut self,
        spec: &SystemSpec,
        data: &Transitions,
        observer: &mut dyn Observer,
    ) -> Result<FitReport> {
        let all: Vec<usize> = (0..spec.state_dim()).collect();
        let (ens, report) =
            Ensemble::fit_state_deltas(spec, data, &all, &self.config, self.fitted.as_ref(), observer)?;
        self.fitted = Some(ens);
        Ok(report)
    }

    fn spec(&self) -> Option<&SystemSpec> {
        self.fitted.as_ref().map(|f| &f.spec)
    }

    fn noise_variance(&self) -> Result<Vec<f64>> {
        let ens = fitted(&self.fitted, NAME)?;
        Ok(ens
            .outputs
            .iter()
            .map(|o| o.posterior.hyper.noise_std.powi(2))
            .collect())
    }

    fn check(&self, spec: &SystemSpec) -> Result<()> {
        self.config.check_for(spec)
    }

    fn new_tape(&self, particles: usize) -> Result<Tape> {
        new_tape(fitted(&self.fitted, NAME)?, particles)
    }

    fn predict(
        &self,
        x: &[f64],
        u: &[f64],
        tape: &mut Tape,
        mean: &mut [f64],
        var: &mut [f64],
    ) -> Result<()> {
        let (ens, m, t) = predict_latents(&self.fitted, NAME, x, u, tape, mean, var)?;
        let nx = ens.spec.state_dim();
        for p in 0..m {
            for i in 0..nx {
                mean[p * nx + i] = x[p * nx + i] + t.mean(i, p);
                var[p * nx + i] = ens.variance(t, i, p);
            }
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
        let (ens, t) = begin_backward(&self.fitted, NAME, tape, d_mean, d_var, d_x, d_u)?;
        let (m, cap) = (t.m, t.capacity());
        let nx = ens.spec.state_dim();
        d_x.copy_from_slice(d_mean);
        for p in 0..m {
            for i in 0..nx {
                t.g_mean[i * cap + p] = d_mean[p * nx + i];
                t.g_var[i * cap + p] = d_var[p * nx + i];
            }
        }
        ens.backward(t, d_x, d_u);
        Ok(())
    }

    fn clone_model(&self) -> Box<dyn DynamicsModel> {
        Box::new(self.clone())
    }
}
