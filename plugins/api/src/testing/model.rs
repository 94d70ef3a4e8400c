//! [`check_dynamics_model`].

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::numeric::{close, close_scaled, prior_variance, rel_error, richardson};
use crate::model::{DynamicsModel, predict_one};

/// Checks the [`DynamicsModel`] contract of a fitted `model` at the given `(x, u)`
/// points (pick points like the training data; 3–10 are plenty):
/// - `linearize` agrees with `predict` and its `f_x`, `f_u` with central differences
///   of the predicted mean (norm-wise relative error below 1e-5);
/// - `backward` agrees with central differences of `Σ a∘mean + Σ b∘var` for random
///   weights `a`, `b` (relative error below 1e-5);
/// - a batch gives the rows of single predictions, and a tape can be reused;
/// - bad shapes are errors;
/// - a JSON round trip predicts exactly the same.
pub fn check_dynamics_model(model: &dyn DynamicsModel, points: &[(Vec<f64>, Vec<f64>)]) {
    let spec = model
        .spec()
        .expect("check_dynamics_model needs a fitted model")
        .clone();
    let (nx, nu, m) = (spec.state_dim(), spec.input_dim(), points.len());
    assert!(m > 0, "no points to check at");
    let sources = model.noise_sources();
    assert_eq!(sources.len(), nx, "noise_sources must have one entry per state");
    assert!(
        sources.iter().all(|&s| s < nx),
        "noise sources out of range: {sources:?}"
    );

    let x: Vec<f64> = points.iter().flat_map(|p| p.0.iter().copied()).collect();
    let u: Vec<f64> = points.iter().flat_map(|p| p.1.iter().copied()).collect();
    assert_eq!(
        (x.len(), u.len()),
        (m * nx, m * nu),
        "points do not match the spec's dimensions"
    );
    let mut tape = model.new_tape(m).expect("new_tape failed");
    let (mut mean, mut var) = (vec![0.0; m * nx], vec![0.0; m * nx]);
    model
        .predict(&x, &u, &mut tape, &mut mean, &mut var)
        .expect("batched predict failed");
    assert!(
        mean.iter().chain(&var).all(|v| v.is_finite()),
        "prediction is not finite"
    );
    assert!(var.iter().all(|&v| v >= 0.0), "negative variance: {var:?}");

    // Batch rows = single predictions; linearize = predict; Jacobians = differences.
    let prior = prior_variance(model, &points[0].0, &points[0].1, nx);
    for (i, (xi, ui)) in points.iter().enumerate() {
        let (mi, vi) = predict_one(model, xi, ui).expect("single predict failed");
        let rows = i * nx..(i + 1) * nx;
        assert!(
            close(&mean[rows.clone()], &mi),
            "batch row {i} mean {:?} differs from a single prediction {mi:?}",
            &mean[rows.clone()]
        );
        assert!(
            close_scaled(&var[rows.clone()], &vi, &prior),
            "batch row {i} variance {:?} differs from a single prediction {vi:?}",
            &var[rows.clone()]
        );
        let lin = model.linearize(xi, ui).expect("linearize failed");
        assert!(
            close(&lin.mean, &mi),
            "linearize mean differs from predict at point {i}"
        );
        assert!(
            close_scaled(&lin.var, &vi, &prior),
            "linearize variance differs from predict at point {i}"
        );
        assert_eq!(
            (lin.f_x.len(), lin.f_u.len()),
            (nx * nx, nx * nu),
            "Jacobian shapes"
        );
        let (mut fd_x, mut fd_u) = (vec![0.0; nx * nx], vec![0.0; nx * nu]);
        for j in 0..nx + nu {
            let d = richardson(
                |dz| {
                    let (mut xs, mut us) = (xi.clone(), ui.clone());
                    if j < nx {
                        xs[j] += dz
                    } else {
                        us[j - nx] += dz
                    }
                    predict_one(model, &xs, &us).unwrap().0
                },
                if j < nx { xi[j] } else { ui[j - nx] },
            );
            for r in 0..nx {
                if j < nx {
                    fd_x[r * nx + j] = d[r]
                } else {
                    fd_u[r * nu + j - nx] = d[r]
                }
            }
        }
        let ex = rel_error(&lin.f_x, &fd_x, 1e-8);
        let eu = rel_error(&lin.f_u, &fd_u, 1e-8);
        assert!(
            ex < 1e-5,
            "f_x at point {i}: relative error {ex:.2e}\nexact {:?}\nfd    {fd_x:?}",
            lin.f_x
        );
        assert!(
            eu < 1e-5,
            "f_u at point {i}: relative error {eu:.2e}\nexact {:?}\nfd    {fd_u:?}",
            lin.f_u
        );
    }

    // Backward against differences of a random linear functional of (mean, var).
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let a: Vec<f64> = (0..m * nx).map(|_| rng.random_range(-1.0..1.0)).collect();
    let b: Vec<f64> = (0..m * nx).map(|_| rng.random_range(-1.0..1.0)).collect();
    let functional = |x: &[f64], u: &[f64], tape: &mut crate::Tape| -> f64 {
        let (mut mu, mut va) = (vec![0.0; m * nx], vec![0.0; m * nx]);
        model.predict(x, u, tape, &mut mu, &mut va).unwrap();
        mu.iter().zip(&a).map(|(p, q)| p * q).sum::<f64>()
            + va.iter().zip(&b).map(|(p, q)| p * q).sum::<f64>()
    };
    functional(&x, &u, &mut tape);
    let (mut d_x, mut d_u) = (vec![f64::NAN; m * nx], vec![f64::NAN; m * nu]);
    model
        .backward(&mut tape, &a, &b, &mut d_x, &mut d_u)
        .expect("backward failed");
    let mut scratch = model.new_tape(m).unwrap();
    let mut exact = d_x.clone();
    exact.extend_from_slice(&d_u);
    let mut fd = Vec::with_capacity(exact.len());
    for k in 0..m * (nx + nu) {
        let at = if k < m * nx { x[k] } else { u[k - m * nx] };
        fd.push(
            richardson(
                |dz| {
                    let (mut xs, mut us) = (x.clone(), u.clone());
                    if k < m * nx {
                        xs[k] += dz
                    } else {
                        us[k - m * nx] += dz
                    }
                    vec![functional(&xs, &us, &mut scratch)]
                },
                at,
            )[0],
        );
    }
    let e = rel_error(&exact, &fd, 1e-8);
    assert!(
        e < 1e-5,
        "backward: relative error {e:.2e}\nexact {exact:?}\nfd    {fd:?}"
    );

    // Tape reuse, fewer rows than the capacity, and bad shapes.
    let (mut mean2, mut var2) = (vec![0.0; nx], vec![0.0; nx]);
    model
        .predict(&x[..nx], &u[..nu], &mut tape, &mut mean2, &mut var2)
        .expect("predict with fewer rows than the tape holds failed");
    assert!(close(&mean2, &mean[..nx]), "reused tape changed the prediction");
    assert!(
        model
            .predict(&x[..nx - 1], &u[..nu], &mut tape, &mut mean2, &mut var2)
            .is_err(),
        "predict accepted a short state"
    );
    assert!(
        model
            .predict(&x[..nx], &u[..0], &mut tape, &mut mean2, &mut var2)
            .is_err(),
        "predict accepted a missing input"
    );
    assert!(
        model.linearize(&x[..nx - 1], &u[..nu]).is_err(),
        "linearize accepted a short state"
    );

    // Serde round trip.
    let json = serde_json::to_string(model).expect("model does not serialise");
    let back: Box<dyn DynamicsModel> = serde_json::from_str(&json)
        .unwrap_or_else(|e| panic!("model does not deserialise from its own JSON: {e}"));
    let mut tape3 = back.new_tape(m).unwrap();
    let (mut mean3, mut var3) = (vec![0.0; m * nx], vec![0.0; m * nx]);
    back.predict(&x, &u, &mut tape3, &mut mean3, &mut var3).unwrap();
    assert_eq!(
        (mean3, var3),
        (mean, var),
        "the deserialised model predicts differently"
    );
}
