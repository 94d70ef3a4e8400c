//! Numerical helpers of the kit: finite differences that survive round-off, and
//! error measures.

use crate::model::{DynamicsModel, predict_one};

/// Norm-wise relative error `‖a − b‖ / max(‖b‖, floor)`.
pub fn rel_error(a: &[f64], b: &[f64], floor: f64) -> f64 {
    let diff: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
    let norm: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    diff / norm.max(floor)
}

/// Whether `a` and `b` agree per entry to 1e-9 relative, or to 1e-8 of `scale[i]`.
pub(crate) fn close_scaled(a: &[f64], b: &[f64], scale: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .zip(scale)
            .all(|((x, y), s)| (x - y).abs() <= 1e-9 * y.abs() + 1e-8 * s)
}

/// Whether `a` and `b` agree per entry to 1e-9 relative or 1e-12 absolute.
pub(crate) fn close(a: &[f64], b: &[f64]) -> bool {
    close_scaled(a, b, &vec![1e-4; a.len()])
}

/// The prior variance per state entry, read off a prediction far from any data (a
/// GP's variance is a difference of prior-sized terms, so its round-off scales with
/// the prior, not with the — possibly tiny — posterior variance). Zero for models
/// without variance.
pub(crate) fn prior_variance(model: &dyn DynamicsModel, x: &[f64], u: &[f64], nx: usize) -> Vec<f64> {
    let far_x: Vec<f64> = x.iter().map(|v| v + 1e12).collect();
    let far_u: Vec<f64> = u.iter().map(|v| v + 1e12).collect();
    match predict_one(model, &far_x, &far_u) {
        Ok((_, v)) if v.iter().all(|s| s.is_finite()) => v,
        _ => vec![0.0; nx],
    }
}

pub use crate::differences::richardson;
