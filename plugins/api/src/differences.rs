//! Finite differences that survive round-off: Richardson-extrapolated central
//! differences, used by the conformance kit to check derivatives and by models that
//! have no analytic ones (a plant wrapped as a model).

/// The derivative of `f` at offset 0 along one coordinate of magnitude `at`, by
/// Richardson-extrapolated central differences (`(4 D(h/2) − D(h)) / 3`, error
/// O(h⁴)): the step can then be large (1e-3), so round-off in `f` — a GP mean or
/// variance is a sum of large cancelling terms when the Gram matrix is
/// ill-conditioned, a simulator's state is integrated in many small steps — is not
/// amplified into the derivative.
///
/// ```
/// let d = ebpilco_api::differences::richardson(|h| vec![(1.0 + h).sin()], 1.0);
/// assert!((d[0] - 1.0f64.cos()).abs() < 1e-12);
/// ```
pub fn richardson(mut f: impl FnMut(f64) -> Vec<f64>, at: f64) -> Vec<f64> {
    let h = 1e-3 * at.abs().max(1.0);
    let mut central = |h: f64| -> Vec<f64> {
        let (p, m) = (f(h), f(-h));
        p.iter().zip(&m).map(|(a, b)| (a - b) / (2.0 * h)).collect()
    };
    let (d1, d2) = (central(h), central(0.5 * h));
    d1.iter().zip(&d2).map(|(a, b)| (4.0 * b - a) / 3.0).collect()
}
