//! `ebpilco bench pretrain`: one evaluation (value and gradient) of the Bayesian
//! pretraining objective on a cart-pole-sized problem — what each of the L-BFGS
//! iterations of `PretrainPolicy { method = "bayesian" }` costs — and its two dense
//! kernels beside nalgebra's versions of them (which they equal bit for bit).

use ebpilco_api::Error;
use ebpilco_api::simd::SimdLevel;
use ebpilco_policies::pretrain::BayesianObjective;
use ebpilco_policies::pretrain_kernels::{cholesky_inverse, gram};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{hardware_line, time_repeats};

/// Policy inputs of the cart-pole's RBF policy (p, ṗ, θ̇, cos θ, sin θ).
const INPUTS: usize = 5;

/// One row of [`pretrain_report`], median seconds.
#[derive(Debug, Clone, Serialize)]
pub struct PretrainBenchRow {
    /// Demonstrated points `N`.
    pub points: usize,
    /// Basis functions `M`.
    pub basis: usize,
    /// Vector instruction set of the kernels.
    pub simd: &'static str,
    /// One evaluation of the objective and its gradient.
    pub evaluation_s: f64,
    /// `ΦᵀΦ` by [`gram`].
    pub gram_s: f64,
    /// `ΦᵀΦ` by nalgebra's `tr_mul`.
    pub gram_nalgebra_s: f64,
    /// The `M × M` inverse by [`cholesky_inverse`].
    pub inverse_s: f64,
    /// The same by nalgebra's `Cholesky::inverse`.
    pub inverse_nalgebra_s: f64,
}

/// Runs `ebpilco bench pretrain` and prints its table and JSON lines: one row per
/// point count, basis count and level.
pub fn pretrain_report(
    points: &[usize],
    basis: &[usize],
    simd: &[SimdLevel],
    repeats: usize,
) -> Result<Vec<PretrainBenchRow>, Error> {
    println!(
        "Bayesian pretraining objective, {INPUTS} policy inputs, 1 policy output, 1 thread, \
         {repeats} repeats, medians\n{}",
        hardware_line()
    );
    println!(
        "{:>6} {:>6} {:>7} {:>13} {:>9} {:>13} {:>11} {:>15}",
        "N", "basis", "simd", "evaluation s", "gram s", "nalgebra s", "inverse s", "nalgebra s"
    );
    let mut rows = Vec::new();
    for &n in points {
        for &m in basis {
            for &level in simd {
                ebpilco_api::simd::set_max_level(level);
                let row = pretrain_case(n, m, level, repeats)?;
                println!(
                    "{:>6} {:>6} {:>7} {:>13.5} {:>9.5} {:>13.5} {:>11.5} {:>15.5}",
                    row.points,
                    row.basis,
                    row.simd,
                    row.evaluation_s,
                    row.gram_s,
                    row.gram_nalgebra_s,
                    row.inverse_s,
                    row.inverse_nalgebra_s
                );
                rows.push(row);
            }
        }
    }
    ebpilco_api::simd::set_max_level(SimdLevel::Avx512);
    for row in &rows {
        println!("{}", serde_json::to_string(row).expect("plain numbers"));
    }
    Ok(rows)
}

/// One row of [`pretrain_report`]: demonstrations spread over the swing-up's range,
/// centres drawn from them, the parameters where a pretraining starts.
fn pretrain_case(n: usize, m: usize, level: SimdLevel, repeats: usize) -> Result<PretrainBenchRow, Error> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let z: Vec<f64> = (0..n * INPUTS).map(|_| rng.random_range(-1.5..1.5)).collect();
    let y: Vec<f64> = (0..n)
        .map(|r| (2.0 * z[r * INPUTS]).sin() + 0.5 * z[r * INPUTS + 1])
        .collect();
    let mut theta = vec![0.0; INPUTS];
    for _ in 0..m {
        let r = rng.random_range(0..n);
        theta.extend_from_slice(&z[r * INPUTS..(r + 1) * INPUTS]);
    }
    theta.extend(std::iter::repeat_n(-1.0, m));
    theta.push(-2.0);
    let objective = BayesianObjective {
        z: z.clone(),
        targets: vec![y],
        basis: m,
        logdet_weight: 1.0,
        min_log_noise: vec![-7.0],
        mean_precision: vec![0.01],
        dropout_ridge: 0.0,
    };
    let mut grad = vec![0.0; objective.len()];
    let mut value = 0.0;
    let evaluation = time_repeats(repeats, || value = objective.evaluate(&theta, &mut grad));
    if !value.is_finite() {
        return Err(Error::Numerical {
            what: format!("bench pretrain at N = {n}, M = {m}"),
            reason: format!("the objective is {value}"),
        });
    }
    let phi =
        ebpilco_policies::pretrain::design_matrix(&z, &theta[INPUTS..INPUTS + m * INPUTS], &theta[..INPUTS]);
    let mut g = DMatrix::zeros(m, m);
    let ours = time_repeats(repeats, || g = gram(&phi));
    let theirs = time_repeats(repeats, || g = phi.tr_mul(&phi));
    // B̃ = I + s² σ⁻² ΦᵀΦ as the objective forms it at `theta` (s² = e⁻², σ² = e⁻⁴).
    let scale = 2.0f64.exp();
    let b = DMatrix::from_fn(m, m, |i, j| scale * g[(i, j)] + f64::from(u8::from(i == j)));
    let chol = b.cholesky().ok_or_else(|| Error::Numerical {
        what: format!("bench pretrain at N = {n}, M = {m}"),
        reason: "B̃ is not positive definite".into(),
    })?;
    let mut inv = DMatrix::zeros(m, m);
    let inverse = time_repeats(repeats, || inv = cholesky_inverse(chol.l_dirty()));
    let inverse_nalgebra = time_repeats(repeats, || inv = chol.inverse());
    Ok(PretrainBenchRow {
        points: n,
        basis: m,
        simd: level.name(),
        evaluation_s: evaluation.median_s,
        gram_s: ours.median_s,
        gram_nalgebra_s: theirs.median_s,
        inverse_s: inverse.median_s,
        inverse_nalgebra_s: inverse_nalgebra.median_s,
    })
}
