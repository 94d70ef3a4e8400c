//! What the two GP dynamics models share around their [`Ensemble`]: the fitted-state
//! checks, the tape, and the serde plumbing.

use ebpilco_api::model::{batch_rows, not_fitted};
use ebpilco_api::{Error, Result, SystemSpec, Tape};

use crate::ensemble::{Ensemble, EnsembleTape};

/// The fitted ensemble, or the "not fitted" error for `model`.
pub fn fitted<'a>(fitted: &'a Option<Ensemble>, model: &str) -> Result<&'a Ensemble> {
    fitted.as_ref().ok_or_else(|| not_fitted(model))
}

/// A boxed tape for up to `particles` rows.
pub fn new_tape(ens: &Ensemble, particles: usize) -> Result<Tape> {
    if particles == 0 {
        return Err(Error::invalid("new_tape", "needs at least one particle"));
    }
    Ok(Box::new(ens.tape(particles)))
}

/// The ensemble tape inside `tape`, or an error if it was made by another model.
pub fn tape_mut<'a>(tape: &'a mut Tape, model: &str) -> Result<&'a mut EnsembleTape> {
    tape.downcast_mut::<EnsembleTape>()
        .ok_or_else(|| Error::invalid(model, "the tape was not made by this model's new_tape"))
}

/// Checks the slices of a backward call against the last prediction on the tape.
pub fn check_backward(
    spec: &SystemSpec,
    m: usize,
    d_mean: &[f64],
    d_var: &[f64],
    d_x: &[f64],
    d_u: &[f64],
) -> Result<()> {
    let (nx, nu) = (spec.state_dim(), spec.input_dim());
    for (what, len, expected) in [
        ("d_mean", d_mean.len(), m * nx),
        ("d_var", d_var.len(), m * nx),
        ("d_x", d_x.len(), m * nx),
        ("d_u", d_u.len(), m * nu),
    ] {
        if len != expected {
            return Err(Error::Dimension {
                what: format!("backward {what}"),
                expected,
                got: len,
            });
        }
    }
    Ok(())
}

/// Shape checks of a predict call, returning the number of rows.
pub fn check_predict(spec: &SystemSpec, x: &[f64], u: &[f64], mean: &[f64], var: &[f64]) -> Result<usize> {
    batch_rows(spec, x, u, &[mean, var])
}

/// The shared start of a model's `predict`: checks the shapes, runs the ensemble on
/// the tape, and hands back what the model maps to next states.
pub fn predict_latents<'a>(
    fitted_ensemble: &'a Option<Ensemble>,
    model: &str,
    x: &[f64],
    u: &[f64],
    tape: &'a mut Tape,
    mean: &[f64],
    var: &[f64],
) -> Result<(&'a Ensemble, usize, &'a mut EnsembleTape)> {
    let ens = fitted(fitted_ensemble, model)?;
    let m = check_predict(&ens.spec, x, u, mean, var)?;
    let t = tape_mut(tape, model)?;
    ens.predict(x, u, m, t)?;
    Ok((ens, m, t))
}

/// The shared start of a model's `backward`: the ensemble and tape, with the slices
/// checked against the last prediction; `d_x` and `d_u` are zeroed.
pub fn begin_backward<'a>(
    fitted_ensemble: &'a Option<Ensemble>,
    model: &str,
    tape: &'a mut Tape,
    d_mean: &[f64],
    d_var: &[f64],
    d_x: &mut [f64],
    d_u: &mut [f64],
) -> Result<(&'a Ensemble, &'a mut EnsembleTape)> {
    let ens = fitted(fitted_ensemble, model)?;
    let t = tape_mut(tape, model)?;
    check_backward(&ens.spec, t.m, d_mean, d_var, d_x, d_u)?;
    d_x.fill(0.0);
    d_u.fill(0.0);
    Ok((ens, t))
}
