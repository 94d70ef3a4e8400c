//! The particle simulation of a policy on a dynamics model — the one used by policy
//! search (with its reverse pass), by the model's predictions of a trial and by the
//! simulated demonstrations of pretraining — so that what is plotted and imitated is
//! what the optimiser simulates.
//!
//! Each particle starts from `x0 ~ N(x0_mean, diag(x0_std²))`; at each step the policy acts
//! on the particle's (optionally noisy) state and the next state is sampled from the
//! model as `x' = mean + √var ⊙ ε`, one standard-normal draw per particle and noise
//! source ([`DynamicsModel::noise_sources`]), so entries that share a source (a position
//! and its velocity) share the draw. The draws come from the caller's ChaCha stream, in
//! a fixed order per step: the measurement noise (if any), the policy's dropout masks
//! (if any), the input noise (if any), then the model's `ε`.
//!
//! ```
//! use ebpilco_api::particles::{ParticleRollout, Simulation};
//! # use ebpilco_api::{DynamicsModel, Policy};
//! # fn predict(model: &dyn DynamicsModel, policy: &dyn Policy) -> ebpilco_api::Result<()> {
//! use rand::SeedableRng;
//! // 100 particles over 60 states (59 transitions), forward only: no tapes kept.
//! let mut rollout = ParticleRollout::forward_only(model, 100, 60)?;
//! let sim = Simulation { model, policy, cost: None, x0_mean: &[0.0; 4], x0_std: &[0.01; 4] };
//! rollout.forward(&sim, 0.0, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1))?;
//! let last_states: &[f64] = &rollout.states[59]; // 100 × nx, row-major
//! # Ok(()) }
//! ```

use crate::{Cost, Dropout, DynamicsModel, Error, Policy, Result, Tape};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Variances at or below this are treated as zero (no sampling noise, no gradient
/// through the square root, whose derivative would blow up).
const VAR_FLOOR: f64 = 1e-16;

/// What the particles are simulated on: the model, the policy acting, the cost of
/// each step, and the initial-state distribution `N(x0_mean, diag(x0_std²))`.
#[derive(Clone, Copy)]
pub struct Simulation<'a> {
    /// The dynamics the particles follow.
    pub model: &'a dyn DynamicsModel,
    /// The policy acting on each particle.
    pub policy: &'a dyn Policy,
    /// The cost of each step (`None`: a prediction, no cost estimate).
    pub cost: Option<&'a dyn Cost>,
    /// Mean of the initial state.
    pub x0_mean: &'a [f64],
    /// Standard deviation of each initial-state entry.
    pub x0_std: &'a [f64],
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
    /// Whether the tapes of every step are kept for [`Self::backward`] (the policy then
    /// acts through [`Policy::act_batch`]); forward-only rollouts call [`Policy::act`]
    /// per particle, as a plant rollout does, and reuse one model tape.
    gradients: bool,
    /// States per step, `M × nx` each (`steps` of them).
    pub states: Vec<Vec<f64>>,
    /// Inputs per step, `M × nu` each: what the policy gave (before any input noise).
    pub inputs: Vec<Vec<f64>>,
    eps: Vec<Vec<f64>>,
    /// Sample the model at each step (false: each particle follows the model's mean
    /// from its sampled initial state).
    sample_model: bool,
    /// Std of Gaussian noise added to each input the model receives (clipped to the
    /// input bounds); forward-only rollouts only. 0: none.
    input_noise_std: f64,
    /// The noisy inputs of the current step (empty without input noise).
    noisy: Vec<f64>,
    bounds: Vec<crate::Bounds>,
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
    /// transitions, as the reference: 60 states for 3 s at 0.05 s), with every step's
    /// tapes kept for [`Self::backward`]; the policy must be differentiable.
    pub fn new(
        model: &dyn DynamicsModel,
        policy: &dyn Policy,
        particles: usize,
        steps: usize,
    ) -> Result<Self> {
        Self::build(model, Some(policy), particles, steps)
    }

    /// Buffers for a forward-only rollout (no reverse pass): the policy acts through
    /// [`Policy::act`], so any policy works, and one model tape serves every step.
    pub fn forward_only(model: &dyn DynamicsModel, particles: usize, steps: usize) -> Result<Self> {
        Self::build(model, None, particles, steps)
    }

    fn build(
        model: &dyn DynamicsModel,
        policy: Option<&dyn Policy>,
        particles: usize,
        steps: usize,
    ) -> Result<Self> {
        let invalid = |reason: String| Error::invalid("ParticleRollout", reason);
        let spec = model
            .spec()
            .ok_or_else(|| invalid("the model has not been fitted".into()))?;
        let (nx, nu, m) = (spec.state_dim(), spec.input_dim(), particles);
        if m == 0 || steps == 0 {
            return Err(invalid("needs at least one particle and one step".into()));
        }
        let sources = model.noise_sources();
        if sources.len() != nx || sources.iter().any(|&s| s >= nx) {
            return Err(invalid(format!(
                "the model's noise sources {sources:?} do not index its {nx} states"
            )));
        }
        // Per step and particle: states, noise, stds, inputs, a cost (the tapes come on top).
        crate::memory::check_fits(
            "McPilco.particles",
            &format!("a rollout of {m} particles over {steps} steps"),
            steps as f64 * m as f64 * (4 * nx + nu + 1) as f64 * 8.0,
            crate::memory::total_bytes(),
            "use fewer particles or a shorter horizon",
        )?;
        let kept = if policy.is_some() { steps } else { 1 };
        let tapes = |f: &dyn Fn() -> Result<Tape>| (0..kept).map(|_| f()).collect::<Result<Vec<_>>>();
        Ok(ParticleRollout {
            m,
            steps,
            nx,
            nu,
            sources,
            gradients: policy.is_some(),
            states: vec![vec![0.0; m * nx]; steps],
            inputs: vec![vec![0.0; m * nu]; steps],
            eps: vec![vec![0.0; m * nx]; steps],
            sample_model: true,
            input_noise_std: 0.0,
            noisy: Vec::new(),
            bounds: spec.input_bounds.clone(),
            measurement_std: 0.0,
            added_var: vec![0.0; nx],
            measured: Vec::new(),
            std: vec![vec![0.0; m * nx]; steps],
            costs: vec![vec![0.0; m]; steps],
            mean: vec![0.0; m * nx],
            var: vec![0.0; m * nx],
            model_tapes: tapes(&|| model.new_tape(m))?,
            policy_tapes: match policy {
                Some(policy) => tapes(&|| policy.new_tape(m))?,
                None => Vec::new(),
            },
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
        crate::error::check_vector("noise variance", &self.added_var, self.nx)
    }

    /// Makes the policy see each particle's state plus `N(0, std²)` measurement noise
    /// per entry, drawn fresh each step (0: the state itself).
    pub fn set_measurement_std(&mut self, std: f64) {
        self.measurement_std = std;
        if std > 0.0 && self.measured.is_empty() {
            self.measured = vec![vec![0.0; self.m * self.nx]; self.steps];
        }
    }

    /// Makes the particles follow the model's mean from their sampled initial states
    /// (`false`) instead of sampling it at each step (`true`, the default).
    pub fn set_model_sampling(&mut self, on: bool) {
        self.sample_model = on;
    }

    /// Adds `N(0, std²)` noise to each input the model receives, clipped to the input
    /// bounds; the recorded [`Self::inputs`] stay the policy's own. Pretraining uses it
    /// to show the imitated controller's feedback away from its nominal path (noise
    /// injection as in DART, Laskey et al. 2017). Forward-only rollouts only: the
    /// reverse pass does not go through the noise. 0: none.
    pub fn set_input_noise(&mut self, std: f64) -> Result<()> {
        if !(std >= 0.0 && std.is_finite()) {
            return Err(Error::invalid(
                "ParticleRollout",
                format!("input noise std must be finite and non-negative, not {std}"),
            ));
        }
        if std > 0.0 && self.gradients {
            return Err(Error::invalid(
                "ParticleRollout",
                "input noise is for forward-only rollouts (the reverse pass does not go through it)",
            ));
        }
        self.input_noise_std = std;
        self.noisy = vec![0.0; self.m * self.nu];
        Ok(())
    }

    /// Number of particles.
    pub fn particles(&self) -> usize {
        self.m
    }

    /// Simulates the particles of `sim` from `x0 ~ N(x0_mean, diag(x0_std²))` with fresh noise from
    /// `rng`, policy dropout `p_dropout` (rollouts with gradients only), and returns the cost
    /// estimate `J = Σ_t mean_particles c(x_t, u_t)` and `Σ_t std_particles c(x_t, u_t)`
    /// (both 0 without a cost).
    pub fn forward(&mut self, sim: &Simulation, p_dropout: f64, rng: &mut ChaCha8Rng) -> Result<(f64, f64)> {
        let Simulation {
            model,
            policy,
            cost,
            x0_mean,
            x0_std,
        } = *sim;
        let (m, nx, nu) = (self.m, self.nx, self.nu);
        crate::error::check_vector("particle initial mean", x0_mean, nx)?;
        crate::error::check_vector("particle initial std", x0_std, nx)?;
        if p_dropout > 0.0 && !self.gradients {
            return Err(Error::invalid(
                "ParticleRollout",
                "dropout needs a rollout with gradients (ParticleRollout::new)",
            ));
        }
        for p in 0..m {
            for i in 0..nx {
                let e: f64 = StandardNormal.sample(rng);
                self.states[0][p * nx + i] = x0_mean[i] + x0_std[i] * e;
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
            if self.gradients {
                let dropout = (p_dropout > 0.0).then_some(Dropout {
                    p: p_dropout,
                    rng: &mut *rng,
                });
                policy.act_batch(seen, t, dropout, &mut self.policy_tapes[t], &mut self.inputs[t])?;
            } else {
                let u = &mut self.inputs[t];
                for p in 0..m {
                    policy.act(&seen[p * nx..(p + 1) * nx], t, &mut u[p * nu..(p + 1) * nu])?;
                }
            }
            if let Some(cost) = cost {
                cost.batch_value(&self.states[t], &self.inputs[t], &mut self.costs[t]);
                let c = &self.costs[t];
                let mean_c = c.iter().sum::<f64>() / m as f64;
                let var_c = c.iter().map(|v| (v - mean_c).powi(2)).sum::<f64>() / (m.max(2) - 1) as f64;
                total += mean_c;
                spread += var_c.sqrt();
            }
            if t + 1 == self.steps {
                break;
            }
            // The recorded inputs stay the policy's; the noisy ones go to the model only.
            let applied: &[f64] = if self.input_noise_std > 0.0 {
                self.noisy.clone_from(&self.inputs[t]);
                for (k, v) in self.noisy.iter_mut().enumerate() {
                    let e: f64 = StandardNormal.sample(rng);
                    let b = &self.bounds[k % nu];
                    *v = (*v + self.input_noise_std * e).clamp(b.lower, b.upper);
                }
                &self.noisy
            } else {
                &self.inputs[t]
            };
            let tape = if self.gradients { t } else { 0 };
            model.predict(
                &self.states[t],
                applied,
                &mut self.model_tapes[tape],
                &mut self.mean,
                &mut self.var,
            )?;
            // One standard-normal draw per particle and noise source; entries that share
            // a source (a position and its velocity) share the draw.
            let eps = &mut self.eps[t];
            if self.sample_model {
                for v in eps.iter_mut() {
                    *v = StandardNormal.sample(rng);
                }
            } else {
                eps.fill(0.0);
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
    /// parameters, *added* into `d_theta` (rollouts made with [`Self::new`] only).
    pub fn backward(
        &mut self,
        model: &dyn DynamicsModel,
        policy: &dyn Policy,
        cost: &dyn Cost,
        d_theta: &mut [f64],
    ) -> Result<()> {
        if !self.gradients {
            return Err(Error::invalid(
                "ParticleRollout::backward",
                "a forward-only rollout keeps no tapes (make it with ParticleRollout::new)",
            ));
        }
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
