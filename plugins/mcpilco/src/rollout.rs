//! The particle rollout with its reverse pass.

use ebpilco_api::{Cost, Dropout, DynamicsModel, Error, Policy, Result, Tape};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Variances at or below this are treated as zero (no sampling noise, no gradient
/// through the square root, whose derivative would blow up).
const VAR_FLOOR: f64 = 1e-16;

/// What the particles are simulated on: the model, the policy acting, the cost of
/// each step, and the initial-state distribution `N(x0_mean, x0_var·I)`.
#[derive(Clone, Copy)]
pub struct Simulation<'a> {
    /// The dynamics the particles follow.
    pub model: &'a dyn DynamicsModel,
    /// The policy acting on each particle.
    pub policy: &'a dyn Policy,
    /// The cost of each step.
    pub cost: &'a dyn Cost,
    /// Mean of the initial state.
    pub x0_mean: &'a [f64],
    /// Variance of each initial-state entry.
    pub x0_var: f64,
}

/// Buffers for `M` particles over `T` steps, reused across optimisation steps: the
/// model's and the policy's tapes per step, the states, inputs, noise draws and
/// predictions. Nothing is allocated per particle or per step after [`Self::new`].
pub struct ParticleRollout {
    m: usize,
    steps: usize,
    nx: usize,
    nu: usize,
    sources: Vec<usize>,
    /// States per step, `M × nx` each (`steps` of them).
    pub states: Vec<Vec<f64>>,
    /// Inputs per step, `M × nu` each.
    pub inputs: Vec<Vec<f64>>,
    eps: Vec<Vec<f64>>,
    /// Std of the measurement noise the policy sees (0: none).
    measurement_std: f64,
    /// What the policy saw per step, `M × nx` each (empty without measurement noise).
    measured: Vec<Vec<f64>>,
    /// Per state entry, variance added to the model's latent variance of each step's
    /// draw (zeros: the latent distribution, as the reference).
    added_var: Vec<f64>,
    std: Vec<Vec<f64>>,
    costs: Vec<Vec<f64>>,
    mean: Vec<f64>,
    var: Vec<f64>,
    model_tapes: Vec<Tape>,
    policy_tapes: Vec<Tape>,
    g_x: Vec<f64>,
    g_next: Vec<f64>,
    g_u: Vec<f64>,
    d_mean: Vec<f64>,
    d_var: Vec<f64>,
    d_x: Vec<f64>,
    d_u: Vec<f64>,
    weights: Vec<f64>,
}

impl ParticleRollout {
    /// Buffers for `particles` particles over `steps` states (`steps − 1` model
    /// transitions, as the reference: 60 states for 3 s at 0.05 s).
    pub fn new(
        model: &dyn DynamicsModel,
        policy: &dyn Policy,
        particles: usize,
        steps: usize,
    ) -> Result<Self> {
        let spec = model
            .spec()
            .ok_or_else(|| Error::invalid("ParticleRollout", "the model has not been fitted"))?;
        let (nx, nu, m) = (spec.state_dim(), spec.input_dim(), particles);
        if m == 0 || steps < 2 {
            return Err(Error::invalid(
                "ParticleRollout",
                "needs at least one particle and two steps",
            ));
        }
        // Per step and particle: states, noise, stds, inputs, a cost (the tapes come on top).
        ebpilco_api::memory::check_fits(
            "McPilco.particles",
            &format!("a rollout of {m} particles over {steps} steps"),
            steps as f64 * m as f64 * (4 * nx + nu + 1) as f64 * 8.0,
            ebpilco_api::memory::total_bytes(),
            "use fewer particles or a shorter horizon",
        )?;
        let tapes = |f: &dyn Fn() -> Result<Tape>| (0..steps).map(|_| f()).collect::<Result<Vec<_>>>();
        Ok(ParticleRollout {
            m,
            steps,
            nx,
            nu,
            sources: model.noise_sources(),
            states: vec![vec![0.0; m * nx]; steps],
            inputs: vec![vec![0.0; m * nu]; steps],
            eps: vec![vec![0.0; m * nx]; steps],
            measurement_std: 0.0,
            added_var: vec![0.0; nx],
            measured: Vec::new(),
            std: vec![vec![0.0; m * nx]; steps],
            costs: vec![vec![0.0; m]; steps],
            mean: vec![0.0; m * nx],
            var: vec![0.0; m * nx],
            model_tapes: tapes(&|| model.new_tape(m))?,
            policy_tapes: tapes(&|| policy.new_tape(m))?,
            g_x: vec![0.0; m * nx],
            g_next: vec![0.0; m * nx],
            g_u: vec![0.0; m * nu],
            d_mean: vec![0.0; m * nx],
            d_var: vec![0.0; m * nx],
            d_x: vec![0.0; m * nx],
            d_u: vec![0.0; m * nu],
            weights: vec![1.0 / m as f64; m],
        })
    }

    /// Makes each step's draw come from the model's predictive distribution of a
    /// measured state, latent variance plus [`DynamicsModel::noise_variance`], instead of
    /// the latent distribution alone (`false`, the reference).
    pub fn set_model_noise(&mut self, model: &dyn DynamicsModel, on: bool) -> Result<()> {
        self.added_var = if on {
            model.noise_variance()?
        } else {
            vec![0.0; self.nx]
        };
        ebpilco_api::error::check_vector("noise variance", &self.added_var, self.nx)
    }

    /// Makes the policy see each particle's state plus `N(0, std²)` measurement noise
    /// per entry, drawn fresh each step (0: the state itself).
    pub fn set_measurement_std(&mut self, std: f64) {
        self.measurement_std = std;
        if std > 0.0 && self.measured.is_empty() {
            self.measured = vec![vec![0.0; self.m * self.nx]; self.steps];
        }
    }

    /// Number of particles.
    pub fn particles(&self) -> usize {
        self.m
    }

    /// Simulates the particles of `sim` from `x0 ~ N(x0_mean, x0_var·I)` with fresh noise from
    /// `rng`, policy dropout `p_dropout`, and returns the cost estimate
    /// `J = Σ_t mean_particles c(x_t, u_t)` and `Σ_t std_particles c(x_t, u_t)`.
    pub fn forward(&mut self, sim: &Simulation, p_dropout: f64, rng: &mut ChaCha8Rng) -> Result<(f64, f64)> {
        let Simulation {
            model,
            policy,
            cost,
            x0_mean,
            x0_var,
        } = *sim;
        let (m, nx) = (self.m, self.nx);
        let x0_std = x0_var.sqrt();
        for p in 0..m {
            for i in 0..nx {
                let e: f64 = StandardNormal.sample(rng);
                self.states[0][p * nx + i] = x0_mean[i] + x0_std * e;
            }
        }
        let (mut total, mut spread) = (0.0, 0.0);
        for t in 0..self.steps {
            // The policy acts on what a sensor would report: the particle's state plus
            // measurement noise (none by default, as the reference). The noise is additive,
            // so the backward pass is unchanged: ∂(x + σε)/∂x = I.
            let seen = if self.measurement_std > 0.0 {
                let seen = &mut self.measured[t];
                for (y, x) in seen.iter_mut().zip(&self.states[t]) {
                    let e: f64 = StandardNormal.sample(rng);
                    *y = x + self.measurement_std * e;
                }
                &self.measured[t]
            } else {
                &self.states[t]
            };
            let dropout = (p_dropout > 0.0).then_some(Dropout {
                p: p_dropout,
                rng: &mut *rng,
            });
            policy.act_batch(seen, t, dropout, &mut self.policy_tapes[t], &mut self.inputs[t])?;
            cost.batch_value(&self.states[t], &self.inputs[t], &mut self.costs[t]);
            let c = &self.costs[t];
            let mean_c = c.iter().sum::<f64>() / m as f64;
            let var_c = c.iter().map(|v| (v - mean_c).powi(2)).sum::<f64>() / (m.max(2) - 1) as f64;
            total += mean_c;
            spread += var_c.sqrt();
            if t + 1 == self.steps {
                break;
            }
            model.predict(
                &self.states[t],
                &self.inputs[t],
                &mut self.model_tapes[t],
                &mut self.mean,
                &mut self.var,
            )?;
            // One standard-normal draw per particle and noise source; entries that share
            // a source (a position and its velocity) share the draw.
            let eps = &mut self.eps[t];
            for v in eps.iter_mut() {
                *v = StandardNormal.sample(rng);
            }
            let (next, std) = (&mut self.states[t + 1], &mut self.std[t]);
            for p in 0..m {
                for i in 0..nx {
                    let k = p * nx + i;
                    // ∂std/∂var = 1/(2 std) whatever is added: the backward pass is unchanged.
                    let v = self.var[k] + self.added_var[i];
                    std[k] = if v > VAR_FLOOR { v.sqrt() } else { 0.0 };
                    next[k] = self.mean[k] + std[k] * eps[p * nx + self.sources[i]];
                }
            }
        }
        Ok((total, spread))
    }

    /// The gradient of the last [`Self::forward`]'s `J` with respect to the policy
    /// parameters, *added* into `d_theta`.
    pub fn backward(
        &mut self,
        model: &dyn DynamicsModel,
        policy: &dyn Policy,
        cost: &dyn Cost,
        d_theta: &mut [f64],
    ) -> Result<()> {
        let (m, nx) = (self.m, self.nx);
        for t in (0..self.steps).rev() {
            self.g_x.fill(0.0);
            self.g_u.fill(0.0);
            cost.batch_backward(
                &self.states[t],
                &self.inputs[t],
                &self.weights,
                &mut self.g_x,
                &mut self.g_u,
            );
            if t + 1 < self.steps {
                // Through the sample x' = mean + std ⊙ ε: ∂/∂mean = g, ∂/∂var = g ε / (2 std).
                for p in 0..m {
                    for i in 0..nx {
                        let k = p * nx + i;
                        self.d_mean[k] = self.g_next[k];
                        let s = self.std[t][k];
                        self.d_var[k] = if s > 0.0 {
                            self.g_next[k] * self.eps[t][p * nx + self.sources[i]] / (2.0 * s)
                        } else {
                            0.0
                        };
                    }
                }
                model.backward(
                    &mut self.model_tapes[t],
                    &self.d_mean,
                    &self.d_var,
                    &mut self.d_x,
                    &mut self.d_u,
                )?;
                for (g, d) in self.g_x.iter_mut().zip(&self.d_x) {
                    *g += d;
                }
                for (g, d) in self.g_u.iter_mut().zip(&self.d_u) {
                    *g += d;
                }
            }
            policy.backward(&mut self.policy_tapes[t], &self.g_u, &mut self.g_x, d_theta)?;
            std::mem::swap(&mut self.g_x, &mut self.g_next);
        }
        Ok(())
    }

    /// Input dimension (for callers that size buffers).
    pub fn input_dim(&self) -> usize {
        self.nu
    }
}
