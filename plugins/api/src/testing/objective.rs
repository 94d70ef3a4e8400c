//! [`check_objective`].

use super::numeric::{rel_error, richardson};
use crate::optim::Objective;

/// Checks the analytic gradient of `objective` at `x` against Richardson-extrapolated
/// central differences, coordinate by coordinate: the norm-wise relative error
/// (floor 1e-8) must be below `tolerance`. Returns the error, for reporting.
pub fn check_objective(objective: &mut dyn Objective, x: &[f64], tolerance: f64) -> f64 {
    let mut grad = vec![0.0; x.len()];
    let value = objective.value_and_gradient(x, &mut grad);
    assert!(
        value.is_finite(),
        "objective not finite at the check point: {value}"
    );
    assert!(
        grad.iter().all(|g| g.is_finite()),
        "gradient not finite at the check point"
    );
    let mut scratch = vec![0.0; x.len()];
    let mut shifted = x.to_vec();
    let numeric: Vec<f64> = (0..x.len())
        .map(|i| {
            richardson(
                |h| {
                    shifted[i] = x[i] + h;
                    let v = objective.value_and_gradient(&shifted, &mut scratch);
                    shifted[i] = x[i];
                    vec![v]
                },
                x[i],
            )[0]
        })
        .collect();
    let error = rel_error(&grad, &numeric, 1e-8);
    let worst = (0..x.len())
        .max_by(|&a, &b| {
            (grad[a] - numeric[a])
                .abs()
                .total_cmp(&(grad[b] - numeric[b]).abs())
        })
        .unwrap_or(0);
    assert!(
        error < tolerance,
        "gradient relative error {error:.3e} ≥ {tolerance:.1e}; worst coordinate {worst}: analytic {} vs numeric {}",
        grad[worst],
        numeric[worst]
    );
    error
}
