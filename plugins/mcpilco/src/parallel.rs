//! Particle blocks evaluated in parallel: the particles are split into blocks, each
//! with its own buffers and random stream, run on rayon's pool, and their costs and
//! gradients combined with weights `m_block / M`.

use ebpilco_api::{DynamicsModel, Policy, Result};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use ebpilco_api::particles::{ParticleRollout, Simulation};

/// `blocks` particle rollouts that together hold `particles` particles.
pub struct ParallelStep {
    blocks: Vec<(ParticleRollout, Vec<f64>, f64)>,
}

impl ParallelStep {
    /// Buffers for `particles` particles over `steps` states in `blocks` blocks.
    pub fn new(
        model: &dyn DynamicsModel,
        policy: &dyn Policy,
        particles: usize,
        steps: usize,
        blocks: usize,
    ) -> Result<Self> {
        let blocks = blocks.clamp(1, particles.max(1));
        let n_theta = policy.parameters().len();
        let base = particles / blocks;
        let blocks = (0..blocks)
            .map(|b| {
                let m = base + usize::from(b < particles % blocks);
                Ok((
                    ParticleRollout::new(model, policy, m, steps)?,
                    vec![0.0; n_theta],
                    m as f64 / particles as f64,
                ))
            })
            .collect::<Result<_>>()?;
        Ok(ParallelStep { blocks })
    }

    /// The model's noise in each step's draw, in every block (see
    /// [`ParticleRollout::set_model_noise`]).
    pub fn set_model_noise(&mut self, model: &dyn DynamicsModel, on: bool) -> Result<()> {
        for (rollout, _, _) in &mut self.blocks {
            rollout.set_model_noise(model, on)?;
        }
        Ok(())
    }

    /// Measurement noise on what the policy sees, in every block (see
    /// [`ParticleRollout::set_measurement_std`]).
    pub fn set_measurement_std(&mut self, std: f64) {
        for (rollout, _, _) in &mut self.blocks {
            rollout.set_measurement_std(std);
        }
    }

    /// Forward only: `(J, Σ_t std)` with fresh draws (each block's stream seeded from `rng`).
    pub fn value(&mut self, sim: &Simulation, p_dropout: f64, rng: &mut ChaCha8Rng) -> Result<(f64, f64)> {
        self.run(sim, p_dropout, rng, None)
    }

    /// Forward and backward: returns `(J, Σ_t std)` and writes `∂J/∂θ` into `grad`.
    pub fn value_and_gradient(
        &mut self,
        sim: &Simulation,
        p_dropout: f64,
        rng: &mut ChaCha8Rng,
        grad: &mut [f64],
    ) -> Result<(f64, f64)> {
        self.run(sim, p_dropout, rng, Some(grad))
    }

    fn run(
        &mut self,
        sim: &Simulation,
        p_dropout: f64,
        rng: &mut ChaCha8Rng,
        grad: Option<&mut [f64]>,
    ) -> Result<(f64, f64)> {
        let seeds: Vec<u64> = self.blocks.iter().map(|_| rng.random()).collect();
        let with_grad = grad.is_some();
        let one = |(block, seed): (&mut (ParticleRollout, Vec<f64>, f64), u64)| -> Result<(f64, f64)> {
            let (rollout, g, _) = block;
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            let out = rollout.forward(sim, p_dropout, &mut r)?;
            if with_grad {
                let cost = sim
                    .cost
                    .ok_or_else(|| ebpilco_api::Error::invalid("ParallelStep", "a gradient needs a cost"))?;
                g.iter_mut().for_each(|v| *v = 0.0);
                rollout.backward(sim.model, sim.policy, cost, g)?;
            }
            Ok(out)
        };
        let results: Vec<Result<(f64, f64)>> = if self.blocks.len() == 1 {
            self.blocks.iter_mut().zip(seeds).map(one).collect()
        } else {
            self.blocks.par_iter_mut().zip(seeds).map(one).collect()
        };
        let (mut j, mut spread) = (0.0, 0.0);
        for (r, (_, _, w)) in results.into_iter().zip(&self.blocks) {
            let (bj, bs) = r?;
            j += w * bj;
            spread += w * bs;
        }
        if let Some(grad) = grad {
            grad.iter_mut().for_each(|v| *v = 0.0);
            for (_, g, w) in &self.blocks {
                for (acc, v) in grad.iter_mut().zip(g) {
                    *acc += w * v;
                }
            }
        }
        Ok((j, spread))
    }
}
