//! The conformance kit: one call per trait checks the contracts every implementation
//! must keep. Plugin authors call these from their own tests:
//!
//! ```ignore
//! #[test]
//! fn conforms() {
//!     ebpilco_api::testing::check_plant(Box::new(MyPlant::default()));
//! }
//! ```
//!
//! The checks panic with a description of the first violated contract, like `assert!`.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::model::{DynamicsModel, predict_one};
use crate::plant::{Plant, rollout};

/// Number of control steps in the rollouts of [`check_plant`].
const CHECK_STEPS: usize = 40;

/// Checks the [`Plant`] contract:
/// - the spec is consistent and the rest state has the spec's dimension;
/// - `reset` puts the plant exactly into the given state;
/// - `step` returns finite states of the right dimension, equal to `state()` after it;
/// - `reset` then the same inputs gives bit-identical states (determinism);
/// - inputs outside the bounds are saturated (same result as the bound);
/// - wrong dimensions and NaN in `reset` or `step` are errors, not panics;
/// - the plant survives a serde round trip through JSON and TOML and the copy
///   reproduces the rollout; `clone_plant` does too.
pub fn check_plant(mut plant: Box<dyn Plant>) {
    let spec = plant.spec();
    spec.check()
        .unwrap_or_else(|e| panic!("spec of {plant:?} is inconsistent: {e}"));
    let (nx, nu) = (spec.state_dim(), spec.input_dim());
    let rest = plant.rest_state();
    assert_eq!(
        rest.len(),
        nx,
        "rest_state has {} entries, spec has {nx} states",
        rest.len()
    );

    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let inputs: Vec<Vec<f64>> = (0..CHECK_STEPS)
        .map(|_| {
            spec.input_bounds
                .iter()
                .map(|b| rng.random_range(b.lower..b.upper))
                .collect()
        })
        .collect();
    let mut x0 = rest.clone();
    for v in &mut x0 {
        *v += rng.random_range(-0.1..0.1);
    }

    plant.reset(&x0).expect("reset to a valid state failed");
    let back = plant.state();
    assert!(
        back.iter()
            .zip(&x0)
            .all(|(a, b)| (a - b).abs() <= 1e-12 * (1.0 + b.abs())),
        "reset({x0:?}) then state() gave {back:?}"
    );
    let first = rollout(plant.as_mut(), &x0, &inputs).expect("rollout with valid inputs failed");
    assert_eq!(first.len(), CHECK_STEPS + 1);
    for (t, x) in first.iter().enumerate() {
        assert_eq!(
            x.len(),
            nx,
            "state at step {t} has {} entries, spec has {nx}",
            x.len()
        );
        assert!(
            x.iter().all(|v| v.is_finite()),
            "state at step {t} is not finite: {x:?}"
        );
    }
    assert_eq!(
        plant.state(),
        first[CHECK_STEPS],
        "state() differs from the last step's result"
    );
    assert_ne!(
        first[0], first[CHECK_STEPS],
        "the state did not change under {CHECK_STEPS} random inputs"
    );

    let second = rollout(plant.as_mut(), &x0, &inputs).unwrap();
    assert_eq!(first, second, "reset + the same inputs gave different states");

    // Saturation: twice the bound acts like the bound.
    let over: Vec<f64> = spec
        .input_bounds
        .iter()
        .map(|b| 2.0 * b.upper - b.lower)
        .collect();
    let at: Vec<f64> = spec.input_bounds.iter().map(|b| b.upper).collect();
    plant.reset(&x0).unwrap();
    let a = plant.step(&over).unwrap();
    plant.reset(&x0).unwrap();
    let b = plant.step(&at).unwrap();
    assert_eq!(a, b, "inputs beyond the upper bound are not saturated");

    // Bad inputs are errors, and leave the plant usable.
    assert!(
        plant.step(&vec![0.0; nu + 1]).is_err(),
        "step accepted {} inputs",
        nu + 1
    );
    let mut nan_u = vec![0.0; nu];
    nan_u[0] = f64::NAN;
    assert!(plant.step(&nan_u).is_err(), "step accepted a NaN input");
    assert!(
        plant.reset(&vec![0.0; nx + 1]).is_err(),
        "reset accepted {} states",
        nx + 1
    );
    let mut nan_x = rest.clone();
    nan_x[0] = f64::NAN;
    assert!(plant.reset(&nan_x).is_err(), "reset accepted a NaN state");

    // Serde round trips and clones reproduce the rollout.
    let json = serde_json::to_string(plant.as_ref()).expect("plant does not serialise to JSON");
    let mut from_json: Box<dyn Plant> = serde_json::from_str(&json)
        .unwrap_or_else(|e| panic!("plant does not deserialise from its JSON {json}: {e}"));
    assert_eq!(
        serde_json::to_string(from_json.as_ref()).unwrap(),
        json,
        "JSON round trip changed the plant"
    );
    assert_eq!(
        rollout(from_json.as_mut(), &x0, &inputs).unwrap(),
        first,
        "JSON copy differs"
    );

    #[derive(serde::Serialize, serde::Deserialize)]
    struct Doc {
        plant: Box<dyn Plant>,
    }
    let text = toml::to_string(&Doc {
        plant: plant.clone_plant(),
    })
    .expect("plant does not serialise to TOML");
    let mut from_toml = toml::from_str::<Doc>(&text)
        .unwrap_or_else(|e| panic!("plant does not deserialise from its TOML\n{text}\n{e}"))
        .plant;
    assert_eq!(
        rollout(from_toml.as_mut(), &x0, &inputs).unwrap(),
        first,
        "TOML copy differs"
    );

    let mut copy = plant.clone_plant();
    assert_eq!(
        rollout(copy.as_mut(), &x0, &inputs).unwrap(),
        first,
        "clone_plant copy differs"
    );
}

/// Norm-wise relative error `‖a − b‖ / max(‖b‖, floor)`.
fn rel_error(a: &[f64], b: &[f64], floor: f64) -> f64 {
    let diff: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
    let norm: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    diff / norm.max(floor)
}

/// Whether `a` and `b` agree per entry to 1e-9 relative, or to 1e-8 of `scale[i]`.
fn close_scaled(a: &[f64], b: &[f64], scale: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .zip(scale)
            .all(|((x, y), s)| (x - y).abs() <= 1e-9 * y.abs() + 1e-8 * s)
}

/// Whether `a` and `b` agree per entry to 1e-9 relative or 1e-12 absolute.
fn close(a: &[f64], b: &[f64]) -> bool {
    close_scaled(a, b, &vec![1e-4; a.len()])
}

/// The prior variance per state entry, read off a prediction far from any data (a
/// GP's variance is a difference of prior-sized terms, so its round-off scales with
/// the prior, not with the — possibly tiny — posterior variance). Zero for models
/// without variance.
fn prior_variance(model: &dyn DynamicsModel, x: &[f64], u: &[f64], nx: usize) -> Vec<f64> {
    let far_x: Vec<f64> = x.iter().map(|v| v + 1e12).collect();
    let far_u: Vec<f64> = u.iter().map(|v| v + 1e12).collect();
    match predict_one(model, &far_x, &far_u) {
        Ok((_, v)) if v.iter().all(|s| s.is_finite()) => v,
        _ => vec![0.0; nx],
    }
}

/// The derivative of `f` at offset 0 along one coordinate of magnitude `at`, by
/// Richardson-extrapolated central differences (`(4 D(h/2) − D(h)) / 3`, error
/// O(h⁴)): the step can then be large (1e-3), so round-off in `f` — a GP mean or
/// variance is a sum of large cancelling terms when the Gram matrix is
/// ill-conditioned — is not amplified into the check.
fn richardson(mut f: impl FnMut(f64) -> Vec<f64>, at: f64) -> Vec<f64> {
    let h = 1e-3 * at.abs().max(1.0);
    let mut central = |h: f64| -> Vec<f64> {
        let (p, m) = (f(h), f(-h));
        p.iter().zip(&m).map(|(a, b)| (a - b) / (2.0 * h)).collect()
    };
    let (d1, d2) = (central(h), central(0.5 * h));
    d1.iter().zip(&d2).map(|(a, b)| (4.0 * b - a) / 3.0).collect()
}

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
