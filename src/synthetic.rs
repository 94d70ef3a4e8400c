//! Synthetic data: random-input rollouts of a plant with measurement noise, as the
//! MC-PILCO reference's exploration makes them (inputs uniform in the bounds, state
//! measurements with additive Gaussian noise, start near the rest state).

use ebpilco_api::{Bounds, Error, Plant, Transitions};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Transitions from `rollouts` random-input rollouts of `steps` each: `x0 ~ N(rest,
/// x0_std²)`, `u_t ~ U(bounds)`, every measured state with `N(0, noise_std²)` added.
pub fn random_rollouts(
    plant: &mut dyn Plant,
    rollouts: usize,
    steps: usize,
    noise_std: f64,
    x0_std: f64,
    seed: u64,
) -> Result<Transitions, Error> {
    let spec = plant.spec();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, 1.0).expect("unit normal");
    let rest = plant.rest_state();
    let mut data = Transitions::default();
    for _ in 0..rollouts {
        let x0: Vec<f64> = rest
            .iter()
            .map(|r| r + x0_std * normal.sample(&mut rng))
            .collect();
        plant.reset(&x0)?;
        let mut measured = Vec::with_capacity(steps + 1);
        let mut inputs = Vec::with_capacity(steps);
        let noisy = |x: Vec<f64>, rng: &mut ChaCha8Rng| -> Vec<f64> {
            x.into_iter()
                .map(|v| v + noise_std * normal.sample(rng))
                .collect()
        };
        measured.push(noisy(x0, &mut rng));
        for _ in 0..steps {
            let u = Bounds::uniform_input(&spec.input_bounds, &mut rng);
            let x = plant.step(&u)?;
            inputs.push(u);
            measured.push(noisy(x, &mut rng));
        }
        data.push_trajectory(&measured, &inputs);
    }
    Ok(data)
}

/// The first `n` transitions of as many [`random_rollouts`] of `steps` each as `n`
/// needs (the benchmarks' training sets of a given size).
pub fn random_transitions(
    plant: &mut dyn Plant,
    n: usize,
    steps: usize,
    noise_std: f64,
    x0_std: f64,
    seed: u64,
) -> Result<Transitions, Error> {
    let steps = steps.max(1);
    let mut data = random_rollouts(plant, n.div_ceil(steps), steps, noise_std, x0_std, seed)?;
    data.states.truncate(n);
    data.inputs.truncate(n);
    data.next_states.truncate(n);
    Ok(data)
}
