//! Benchmarks behind `ebpilco bench`: medians over repeats, machine stated by the
//! caller, human table first and one JSON object per case for scripts.

use std::time::Instant;

use ebpilco_api::{Error, Plant, rollout};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Timing of one benchmark case.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    /// Median wall-clock seconds.
    pub median_s: f64,
    /// Fastest repeat, seconds.
    pub min_s: f64,
    /// Slowest repeat, seconds.
    pub max_s: f64,
    /// Number of timed repeats.
    pub repeats: usize,
}

/// Runs `f` once to warm up, then `repeats` times, and reports the spread.
pub fn time_repeats(repeats: usize, mut f: impl FnMut()) -> Timing {
    f();
    let mut times: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    Timing {
        median_s: times[times.len() / 2],
        min_s: times[0],
        max_s: times[times.len() - 1],
        repeats: times.len(),
    }
}

/// Times rollouts of `seconds` of simulated time from the rest state under seeded
/// uniform random inputs within the bounds (the same sequence every repeat).
pub fn bench_plant(plant: &mut dyn Plant, seconds: f64, repeats: usize, seed: u64) -> Result<Timing, Error> {
    let spec = plant.spec();
    let steps = (seconds / spec.dt).round() as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let inputs: Vec<Vec<f64>> = (0..steps)
        .map(|_| {
            spec.input_bounds
                .iter()
                .map(|b| rng.random_range(b.lower..b.upper))
                .collect()
        })
        .collect();
    let x0 = plant.rest_state();
    rollout(plant, &x0, &inputs)?; // surface errors before timing
    Ok(time_repeats(repeats, || {
        std::hint::black_box(rollout(plant, &x0, &inputs).expect("checked above"));
    }))
}
