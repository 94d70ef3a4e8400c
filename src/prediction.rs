//! The model's particle prediction of a trial: particles drawn from the run's
//! initial-state distribution, each step's input from the policy, the next state
//! sampled from the model as `mean + sqrt(var)·ε` — the way MC-PILCO simulates its
//! particles (one standard-normal draw per particle and noise source, so entries
//! that share a source share the draw). `compare` plots it against the plant.
//!
//! The policy sees the particle's state without measurement noise, like MC-PILCO's
//! particles; the draws come from an explicitly seeded ChaCha stream, so the
//! prediction is reproducible.

use anyhow::Result;
use ebpilco_api::{DynamicsModel, Error, Policy};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Predicted particles: `states[t]` is `M × nx` row-major, `inputs[t]` is `M × nu`.
#[derive(Debug, Clone)]
pub struct Particles {
    /// Number of particles `M`.
    pub particles: usize,
    /// States at steps `0 … steps` (`steps + 1` entries).
    pub states: Vec<Vec<f64>>,
    /// Inputs at steps `0 … steps − 1`.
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

/// Variances at or below this draw no noise (as MC-PILCO's particle rollout).
const VAR_FLOOR: f64 = 1e-16;

/// The randomness a particle simulation draws after the initial states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perturbations {
    /// Sample the model's posterior at each step (false: follow its mean).
    pub sample_model: bool,
    /// Standard deviation of Gaussian noise added to each applied input (clipped to
    /// the input bounds); the recorded inputs stay the policy's own. Pretraining uses
    /// it to show the imitated controller's feedback away from its nominal path
    /// (noise injection as in DART, Laskey et al. 2017). 0: none.
    pub input_noise_std: f64,
}

impl Perturbations {
    /// MC-PILCO's particles: the posterior sampled, inputs as the policy gives them.
    pub const PARTICLES: Perturbations = Perturbations {
        sample_model: true,
        input_noise_std: 0.0,
    };
}

/// Simulates `particles` particles for `steps` steps from `x0 ~ N(x0_mean, x0_var·I)`
/// under `policy` on `model`, with draws from `seed`.
pub fn predict_particles(
    model: &dyn DynamicsModel,
    policy: &dyn Policy,
    x0_mean: &[f64],
    x0_var: f64,
    steps: usize,
    particles: usize,
    seed: u64,
) -> Result<Particles> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Ok(simulate_particles(
        model,
        policy,
        x0_mean,
        x0_var,
        steps,
        particles,
        Perturbations::PARTICLES,
        &mut rng,
    )?)
}

/// [`predict_particles`] with the draws from `rng` and the given perturbations
/// (without model sampling the particles follow the model's mean from their sampled
/// initial states). Draws per step: the input noise (if any), then the model's.
#[allow(clippy::too_many_arguments)]
pub fn simulate_particles(
    model: &dyn DynamicsModel,
    policy: &dyn Policy,
    x0_mean: &[f64],
    x0_var: f64,
    steps: usize,
    particles: usize,
    perturb: Perturbations,
    rng: &mut impl Rng,
) -> ebpilco_api::Result<Particles> {
    let invalid = |reason: String| Error::invalid("particle prediction", reason);
    let spec = model
        .spec()
        .ok_or_else(|| invalid("the model has not been fitted".into()))?;
    let (nx, nu, m) = (spec.state_dim(), spec.input_dim(), particles);
    if m == 0 || x0_mean.len() != nx {
        return Err(invalid(format!(
            "needs at least one particle and an initial mean of {nx} entries"
        )));
    }
    let sources = model.noise_sources();
    if sources.len() != nx || sources.iter().any(|&s| s >= nx) {
        return Err(invalid(format!(
            "the model's noise sources {sources:?} do not index its {nx} states"
        )));
    }
    if !(perturb.input_noise_std >= 0.0 && perturb.input_noise_std.is_finite()) {
        return Err(invalid(format!(
            "input noise std must be finite and non-negative, not {}",
            perturb.input_noise_std
        )));
    }
    let x0_std = x0_var.max(0.0).sqrt();
    let mut x: Vec<f64> = (0..m * nx)
        .map(|k| {
            let e: f64 = StandardNormal.sample(rng);
            x0_mean[k % nx] + x0_std * e
        })
        .collect();
    let mut tape = model.new_tape(m)?;
    let (mut mean, mut var) = (vec![0.0; m * nx], vec![0.0; m * nx]);
    let mut eps = vec![0.0; m * nx];
    let mut noisy = vec![0.0; m * nu];
    let mut out = Particles {
        particles: m,
        states: Vec::with_capacity(steps + 1),
        inputs: Vec::with_capacity(steps),
    };
    for t in 0..steps {
        let mut u = vec![0.0; m * nu];
        for p in 0..m {
            policy.act(&x[p * nx..(p + 1) * nx], t, &mut u[p * nu..(p + 1) * nu])?;
        }
        // The recorded inputs stay the policy's; the noisy ones go to the model only.
        let applied: &[f64] = if perturb.input_noise_std > 0.0 {
            noisy.clone_from(&u);
            for (k, v) in noisy.iter_mut().enumerate() {
                let e: f64 = StandardNormal.sample(rng);
                let b = &spec.input_bounds[k % nu];
                *v = (*v + perturb.input_noise_std * e).clamp(b.lower, b.upper);
            }
            &noisy
        } else {
            &u
        };
        model.predict(&x, applied, &mut tape, &mut mean, &mut var)?;
        if perturb.sample_model {
            for e in eps.iter_mut() {
                *e = StandardNormal.sample(rng);
            }
        }
        let mut next = vec![0.0; m * nx];
        for p in 0..m {
            for i in 0..nx {
                let k = p * nx + i;
                let std = if var[k] > VAR_FLOOR { var[k].sqrt() } else { 0.0 };
                next[k] = mean[k] + std * eps[p * nx + sources[i]];
            }
        }
        out.states.push(std::mem::replace(&mut x, next));
        out.inputs.push(u);
    }
    out.states.push(x);
    Ok(out)
}
