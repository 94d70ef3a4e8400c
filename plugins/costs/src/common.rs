//! Helpers shared by the costs: the saturating map `1 − exp(−g)` with its
//! derivatives, and config checks that name the offending key.

use ebpilco_api::{Error, Result};

/// `sign(v)` with `sign(0) = 0` (unlike [`f64::signum`], which gives ±1 at ±0): the
/// derivative `d|v|/dv` used at the kink of `|v|`.
pub(crate) fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Turns the derivatives of an exponent `g` into those of `c = 1 − exp(−g)`, in place,
/// and returns `c`.
///
/// `grad` holds `∇g` (length `n`) and becomes `∇c = e ∇g`; `hess` holds `∇²g`
/// (`n × n`, row-major) and becomes `∇²c = e (∇²g − ∇g ∇gᵀ)`, with `e = exp(−g)`.
pub(crate) fn saturate(g: f64, grad: &mut [f64], hess: &mut [f64]) -> f64 {
    let n = grad.len();
    let e = (-g).exp();
    for r in 0..n {
        for c in 0..n {
            hess[r * n + c] = e * (hess[r * n + c] - grad[r] * grad[c]);
        }
    }
    grad.iter_mut().for_each(|v| *v *= e);
    1.0 - e
}

/// Rows in a batch of `m` values and the per-row widths of `x` and `u`.
pub(crate) fn batch_dims(x: &[f64], u: &[f64], m: usize) -> (usize, usize) {
    let m = m.max(1);
    (x.len() / m, u.len() / m)
}

/// `index` must address one of `n` state entries.
pub(crate) fn check_index(key: &str, index: usize, n: usize) -> Result<()> {
    if index >= n {
        return Err(Error::invalid(
            key,
            format!("state index {index} is out of range for {n} state entries"),
        ));
    }
    Ok(())
}

/// `values` must have `expected` entries (`of` says what they are counted against).
pub(crate) fn check_len(key: &str, len: usize, expected: usize, of: &str) -> Result<()> {
    if len != expected {
        return Err(Error::invalid(
            key,
            format!("has {len} entries, expected {expected} (one per {of})"),
        ));
    }
    Ok(())
}

/// Every value must be finite.
pub(crate) fn check_finite(key: &str, values: &[f64]) -> Result<()> {
    if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::invalid(
            key,
            format!("entry {i} is {v}, expected a finite number"),
        ));
    }
    Ok(())
}

/// Every value must be finite and strictly positive.
pub(crate) fn check_positive(key: &str, values: &[f64]) -> Result<()> {
    if let Some((i, v)) = values
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v > 0.0))
    {
        return Err(Error::invalid(
            key,
            format!("entry {i} is {v}, expected a positive number"),
        ));
    }
    Ok(())
}

/// Every value must be finite and non-negative.
pub(crate) fn check_non_negative(key: &str, values: &[f64]) -> Result<()> {
    if let Some((i, v)) = values
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
    {
        return Err(Error::invalid(
            key,
            format!("entry {i} is {v}, expected a non-negative number"),
        ));
    }
    Ok(())
}
