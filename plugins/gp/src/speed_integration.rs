//! The speed-integration GP model of MC-PILCO.

use ebpilco_api::model::FitReport;
use ebpilco_api::{DynamicsModel, Error, Observer, PositionVelocity, Result, SystemSpec, Tape, Transitions};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::config::GpConfig;
use crate::ensemble::{Ensemble, delta_name, deserialize_model, serialize_model};
use crate::model_common::{begin_backward, fitted, new_tape, predict_latents};

const NAME: &str = "SpeedIntegrationGp";

/// One GP per velocity predicting its change over a sample time; positions follow
/// by integration (the paper's speed-integration model):
///
/// ```text
/// q̇' = q̇ + Δq̇,     q' = q + T_s q̇ + (T_s/2) Δq̇,     Δq̇ ~ GP
/// ```
///
/// So a position and its velocity share one sampled `Δq̇` ([`DynamicsModel::noise_sources`]),
/// and `f_x`, `f_u` are those of the paper's eq. (fx)–(fu). Needs every state in a
/// position/velocity pair of the [`SystemSpec`]; use [`crate::FullStateGp`] otherwise.
#[derive(Debug, Clone, Default)]
pub struct SpeedIntegrationGp {
    /// Settings.
    pub config: GpConfig,
    fitted: Option<Ensemble>,
}

impl SpeedIntegrationGp {
    /// An unfitted model.
    pub fn new(config: GpConfig) -> Result<Self> {
        config.check()?;
        Ok(SpeedIntegrationGp { config, fitted: None })
    }

    /// The fitted GPs (one per velocity), if fitted.
    pub fn ensemble(&self) -> Option<&Ensemble> {
        self.fitted.as_ref()
    }
}

fn pairs(spec: &SystemSpec) -> Result<&[PositionVelocity]> {
    let covered = spec.position_velocity.len() * 2;
    if covered != spec.state_dim() || spec.position_velocity.is_empty() {
        return Err(Error::invalid(
            NAME,
            format!(
                "needs every state in a position/velocity pair, but the spec pairs {covered} of {} states; use FullStateGp",
                spec.state_dim()
            ),
        ));
    }
    Ok(&spec.position_velocity)
}

impl Serialize for SpeedIntegrationGp {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        serialize_model(&self.config, self.fitted.as_ref(), s)
    }
}

impl<'de> Deserialize<'de> for SpeedIntegrationGp {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let expected = |spec: &SystemSpec| -> Result<Vec<String>> {
            Ok(pairs(spec)?
                .iter()
                .map(|pv| delta_name(spec, pv.velocity))
                .collect())
        };
        let (config, fitted) = deserialize_model(d, &expected)?;
        Ok(SpeedIntegrationGp { config, fitted })
    }
}

#[ebpilco_api::plugin(
    summary = "MC-PILCO's speed-integration model: one SE-ARD (+ optional polynomial part) GP per velocity change, positions integrated",
    example = "type = \"SpeedIntegrationGp\"\ntrain = true\nmin_noise_std = 1e-4\n\n[model.optimizer]\nmethod = \"lbfgs\"\nmax_iterations = 200\n\n[model.sod]\nthreshold = 0.5\nmode = \"relative\"\n"
)]
impl DynamicsModel for SpeedIntegrationGp {
    fn fit(
        &mut self,
        spec: &SystemSpec,
        data: &Transitions,
        observer: &mut dyn Observer,
    ) -> Result<FitReport> {
        let velocities: Vec<usize> = pairs(spec)?.iter().map(|pv| pv.velocity).collect();
        let (ens, report) = Ensemble::fit_state_deltas(
            spec,
            data,
            &velocities,
            &self.config,
            self.fitted.as_ref(),
            observer,
        )?;
        self.fitted = Some(ens);
        Ok(report)
    }

    fn spec(&self) -> Option<&SystemSpec> {
        self.fitted.as_ref().map(|f| &f.spec)
    }

    fn noise_variance(&self) -> Result<Vec<f64>> {
        // As `predict`'s variance: σ_n² on the velocity, (T_s/2)² σ_n² on its position.
        let ens = fitted(&self.fitted, NAME)?;
        let dt = ens.spec.dt;
        let mut n = vec![0.0; ens.spec.state_dim()];
        for (o, pv) in ens.outputs.iter().zip(&ens.spec.position_velocity) {
            let s2 = o.posterior.hyper.noise_std.powi(2);
            n[pv.velocity] = s2;
            n[pv.position] = 0.25 * dt * dt * s2;
        }
        Ok(n)
    }

    fn check(&self, spec: &SystemSpec) -> Result<()> {
        pairs(spec)?;
        self.config.check_for(spec)
    }

    fn noise_sources(&self) -> Vec<usize> {
        let Some(f) = &self.fitted else { return Vec::new() };
        let mut sources: Vec<usize> = (0..f.spec.state_dim()).collect();
        for pv in &f.spec.position_velocity {
            sources[pv.position] = pv.velocity;
        }
        sources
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
        let (nx, dt) = (ens.spec.state_dim(), ens.spec.dt);
        for p in 0..m {
            let (xp, mp, vp) = (
                &x[p * nx..(p + 1) * nx],
                &mut mean[p * nx..(p + 1) * nx],
                &mut var[p * nx..(p + 1) * nx],
            );
            for (g, pv) in ens.spec.position_velocity.iter().enumerate() {
                let (mu, s) = (t.mean(g, p), ens.variance(t, g, p));
                mp[pv.velocity] = xp[pv.velocity] + mu;
                mp[pv.position] = xp[pv.position] + dt * xp[pv.velocity] + 0.5 * dt * mu;
                vp[pv.velocity] = s;
                vp[pv.position] = 0.25 * dt * dt * s;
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
        let (nx, dt) = (ens.spec.state_dim(), ens.spec.dt);
        for p in 0..m {
            let (dm, dv) = (&d_mean[p * nx..(p + 1) * nx], &d_var[p * nx..(p + 1) * nx]);
            for (g, pv) in ens.spec.position_velocity.iter().enumerate() {
                let (q, v) = (pv.position, pv.velocity);
                t.g_mean[g * cap + p] = dm[v] + 0.5 * dt * dm[q];
                t.g_var[g * cap + p] = dv[v] + 0.25 * dt * dt * dv[q];
                d_x[p * nx + q] += dm[q];
                d_x[p * nx + v] += dm[v] + dt * dm[q];
            }
        }
        ens.backward(t, d_x, d_u);
        Ok(())
    }

    fn clone_model(&self) -> Box<dyn DynamicsModel> {
        Box::new(self.clone())
    }
}
