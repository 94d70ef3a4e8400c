//! The model's particle prediction of a trial, made by the particle simulation MC-PILCO
//! optimises on ([`ebpilco_api::particles`]): particles drawn from the run's
//! initial-state distribution, each step's input from the policy, the next state
//! sampled from the model. `compare` plots it against the plant; pretraining simulates
//! its demonstrations with it.
//!
//! The policy sees the particle's state without measurement noise, like MC-PILCO's
//! particles; the draws come from an explicitly seeded ChaCha stream, so the
//! prediction is reproducible.

use anyhow::Result;
use ebpilco_api::particles::{ParticleRollout, Simulation};
use ebpilco_api::{DynamicsModel, Policy};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Predicted particles: `states[t]` is `M × nx` row-major, `inputs[t]` is `M × nu`.
#[derive(Debug, Clone)]
pub struct Particles {
    /// Number of particles `M`.
    pub particles: usize,
    /// States at steps `0 … steps − 1`.
    pub states: Vec<Vec<f64>>,
    /// The policy's inputs at every state (the last one included).
    pub inputs: Vec<Vec<f64>>,
}

impl Particles {
    /// Entry `i` of every particle at step `t` (`i < nx` of states when `input` is
    /// false, of inputs otherwise).
    pub fn column(&self, t: usize, i: usize, input: bool) -> Vec<f64> {
        let rows = if input { &self.inputs } else { &self.states };
        let width = rows[t].len() / self.particles;
        (0..self.particles).map(|p| rows[t][p * width + i]).collect()
    }
}

/// The randomness a particle simulation draws after the initial states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perturbations {
    /// Sample the model's posterior at each step (false: follow its mean).
    pub sample_model: bool,
    /// Standard deviation of Gaussian noise added to each input the model receives
    /// (see [`ParticleRollout::set_input_noise`]). 0: none.
    pub input_noise_std: f64,
}

impl Perturbations {
    /// MC-PILCO's particles: the posterior sampled, inputs as the policy gives them.
    pub const PARTICLES: Perturbations = Perturbations {
        sample_model: true,
        input_noise_std: 0.0,
    };
}

/// The particles and their initial-state distribution `N(x0_mean, diag(x0_std²))`.
#[derive(Debug, Clone, Copy)]
pub struct ParticleStart<'a> {
    /// Number of particles.
    pub particles: usize,
    /// Mean of the initial state.
    pub x0_mean: &'a [f64],
    /// Standard deviation of each initial-state entry.
    pub x0_std: &'a [f64],
}

/// `start.particles` particles over `states` states (`states − 1` model transitions)
/// under `policy` on `model`, with the draws from `rng` and the given perturbations.
pub fn simulate_particles(
    model: &dyn DynamicsModel,
    policy: &dyn Policy,
    start: ParticleStart,
    states: usize,
    perturb: Perturbations,
    rng: &mut ChaCha8Rng,
) -> ebpilco_api::Result<Particles> {
    let mut rollout = ParticleRollout::forward_only(model, start.particles, states)?;
    rollout.set_model_sampling(perturb.sample_model);
    rollout.set_input_noise(perturb.input_noise_std)?;
    let sim = Simulation {
        model,
        policy,
        cost: None,
        x0_mean: start.x0_mean,
        x0_std: start.x0_std,
    };
    rollout.forward(&sim, 0.0, rng)?;
    Ok(Particles {
        particles: start.particles,
        states: std::mem::take(&mut rollout.states),
        inputs: std::mem::take(&mut rollout.inputs),
    })
}

/// MC-PILCO's particles ([`Perturbations::PARTICLES`]) over `states` states, with the
/// draws from a stream seeded by `seed`.
pub fn predict_particles(
    model: &dyn DynamicsModel,
    policy: &dyn Policy,
    start: ParticleStart,
    states: usize,
    seed: u64,
) -> Result<Particles> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Ok(simulate_particles(
        model,
        policy,
        start,
        states,
        Perturbations::PARTICLES,
        &mut rng,
    )?)
}
