//! `ebpilco bench policy`: the RBF policy's batched passes alone, over the time steps
//! of one MC-PILCO step of the cart-pole (a tape per time step, as a rollout keeps
//! them): forward without and with dropout, and backward.

use ebpilco_api::simd::SimdLevel;
use ebpilco_api::{Dropout, Error, Plant, Policy};
use ebpilco_policies::RbfPolicy;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{hardware_line, time_repeats};

/// One row of [`policy_report`]: seconds for all time steps of one optimisation step.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyBenchRow {
    /// Basis functions.
    pub basis: usize,
    /// Particles per time step.
    pub particles: usize,
    /// Time steps (one tape each).
    pub steps: usize,
    /// Vector instruction set of the passes.
    pub simd: &'static str,
    /// Forward passes without dropout (as when a policy acts), median seconds.
    pub forward_s: f64,
    /// Forward passes with dropout p = 0.25 (as in optimisation), median seconds.
    pub forward_dropout_s: f64,
    /// Backward passes, median seconds.
    pub backward_s: f64,
    /// Forward without dropout per basis function and tile of eight particles, ns.
    pub forward_ns_per_tile: f64,
    /// Backward per basis function and tile of eight particles, ns.
    pub backward_ns_per_tile: f64,
}

/// Runs `ebpilco bench policy` and prints its table and JSON lines: one row per basis
/// count in `basis` and level in `simd`, on the cart-pole's policy inputs.
pub fn policy_report(
    basis: &[usize],
    particles: usize,
    steps: usize,
    simd: &[SimdLevel],
    repeats: usize,
) -> Result<Vec<PolicyBenchRow>, Error> {
    println!(
        "RBF policy on the cart-pole's 5 policy inputs, {particles} particles × {steps} time steps \
         (one tape each), 1 thread, {repeats} repeats, medians\n{}",
        hardware_line()
    );
    println!(
        "{:>6} {:>7} {:>11} {:>17} {:>12} {:>14} {:>15}",
        "basis", "simd", "forward s", "fwd+dropout s", "backward s", "fwd ns/tile", "back ns/tile"
    );
    let mut rows = Vec::new();
    for &b in basis {
        for &level in simd {
            ebpilco_api::simd::set_max_level(level);
            let row = policy_case(b, particles, steps, level, repeats)?;
            println!(
                "{:>6} {:>7} {:>11.4} {:>17.4} {:>12.4} {:>14.1} {:>15.1}",
                row.basis,
                row.simd,
                row.forward_s,
                row.forward_dropout_s,
                row.backward_s,
                row.forward_ns_per_tile,
                row.backward_ns_per_tile
            );
            rows.push(row);
        }
    }
    ebpilco_api::simd::set_max_level(SimdLevel::Avx512);
    for row in &rows {
        println!("{}", serde_json::to_string(row).expect("plain numbers"));
    }
    Ok(rows)
}

/// One row of [`policy_report`].
fn policy_case(
    basis: usize,
    particles: usize,
    steps: usize,
    level: SimdLevel,
    repeats: usize,
) -> Result<PolicyBenchRow, Error> {
    let spec = Plant::spec(&ebpilco_plants::CartPoleOde::default());
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut policy = RbfPolicy { basis, learned: None };
    policy.initialize(&spec, &mut rng)?;
    let (nx, nu, n_theta) = (spec.state_dim(), spec.input_dim(), policy.parameters().len());
    // States spread over the swing-up's range, one set per time step.
    let states: Vec<Vec<f64>> = (0..steps)
        .map(|_| {
            (0..particles * nx)
                .map(|_| rng.random_range(-std::f64::consts::PI..std::f64::consts::PI))
                .collect()
        })
        .collect();
    let d_u: Vec<f64> = (0..particles * nu).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut tapes = (0..steps)
        .map(|_| policy.new_tape(particles))
        .collect::<Result<Vec<_>, _>>()?;
    let mut u = vec![0.0; particles * nu];
    let (mut d_x, mut d_theta) = (vec![0.0; particles * nx], vec![0.0; n_theta]);
    let mut failed = None;
    let mut forward = |dropout: bool, masks: &mut ChaCha8Rng| {
        for (t, (x, tape)) in states.iter().zip(tapes.iter_mut()).enumerate() {
            let dropout = dropout.then_some(Dropout {
                p: 0.25,
                rng: &mut *masks,
            });
            if let Err(e) = policy.act_batch(x, t, dropout, tape, &mut u) {
                failed.get_or_insert(e);
            }
        }
    };
    let mut masks = ChaCha8Rng::seed_from_u64(2);
    let plain = time_repeats(repeats, || forward(false, &mut masks));
    let masked = time_repeats(repeats, || forward(true, &mut masks));
    let backward = time_repeats(repeats, || {
        for tape in tapes.iter_mut().rev() {
            if let Err(e) = policy.backward(tape, &d_u, &mut d_x, &mut d_theta) {
                failed.get_or_insert(e);
            }
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    let tiles = (steps * particles.div_ceil(8) * basis) as f64;
    Ok(PolicyBenchRow {
        basis,
        particles,
        steps,
        simd: level.name(),
        forward_s: plain.median_s,
        forward_dropout_s: masked.median_s,
        backward_s: backward.median_s,
        forward_ns_per_tile: plain.median_s / tiles * 1e9,
        backward_ns_per_tile: backward.median_s / tiles * 1e9,
    })
}
