//! [`check_cost`].

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::numeric::{rel_error, richardson};
use crate::cost::Cost;
use crate::spec::SystemSpec;

/// Checks the [`Cost`] contract at the given `(x, u)` points:
/// - `bind` accepts the spec (the checks run on a bound copy of `cost`);
/// - `expand`'s value equals `value`, its gradient and Hessian match
///   Richardson-extrapolated central differences of `value` and of `expand`'s
///   gradient (norm-wise relative error below 1e-6);
/// - `batch_value` equals `value` row by row, and `batch_backward` matches central
///   differences of a random weighting of the batch;
/// - `expand_terminal` matches differences of `terminal`;
/// - the cost survives a JSON round trip.
pub fn check_cost(cost: &dyn Cost, spec: &SystemSpec, points: &[(Vec<f64>, Vec<f64>)]) {
    let mut bound = cost.clone_cost();
    bound
        .bind(spec)
        .unwrap_or_else(|e| panic!("{cost:?} rejects the spec: {e}"));
    let cost = bound.as_ref();
    let (nx, nu, m) = (spec.state_dim(), spec.input_dim(), points.len());
    assert!(m > 0, "no points to check at");
    for (i, (x, u)) in points.iter().enumerate() {
        let e = cost.expand(x, u);
        assert!(
            (e.value - cost.value(x, u)).abs() <= 1e-12 * (1.0 + e.value.abs()),
            "expand value at point {i}"
        );
        assert_eq!(
            (e.c_x.len(), e.c_u.len(), e.c_xx.len(), e.c_uu.len(), e.c_ux.len()),
            (nx, nu, nx * nx, nu * nu, nu * nx),
            "expansion shapes"
        );
        // Gradient by differences of the value, Hessian by differences of the gradient.
        let (mut g, mut h_xx, mut h_uu, mut h_ux) = (
            Vec::new(),
            vec![0.0; nx * nx],
            vec![0.0; nu * nu],
            vec![0.0; nu * nx],
        );
        for j in 0..nx + nu {
            let at = if j < nx { x[j] } else { u[j - nx] };
            let shifted = |dz: f64| {
                let (mut xs, mut us) = (x.clone(), u.clone());
                if j < nx {
                    xs[j] += dz
                } else {
                    us[j - nx] += dz
                }
                (xs, us)
            };
            g.push(
                richardson(
                    |dz| {
                        let (xs, us) = shifted(dz);
                        vec![cost.value(&xs, &us)]
                    },
                    at,
                )[0],
            );
            let d = richardson(
                |dz| {
                    let (xs, us) = shifted(dz);
                    let e = cost.expand(&xs, &us);
                    [e.c_x, e.c_u].concat()
                },
                at,
            );
            for r in 0..nx + nu {
                match (r < nx, j < nx) {
                    (true, true) => h_xx[r * nx + j] = d[r],
                    (false, false) => h_uu[(r - nx) * nu + (j - nx)] = d[r],
                    (false, true) => h_ux[(r - nx) * nx + j] = d[r],
                    (true, false) => {}
                }
            }
        }
        let exact_g = [e.c_x.clone(), e.c_u.clone()].concat();
        for (what, exact, fd) in [
            ("gradient", &exact_g, &g),
            ("c_xx", &e.c_xx, &h_xx),
            ("c_uu", &e.c_uu, &h_uu),
            ("c_ux", &e.c_ux, &h_ux),
        ] {
            let err = rel_error(exact, fd, 1e-8);
            assert!(
                err < 1e-6,
                "{what} at point {i}: relative error {err:.2e}\nexact {exact:?}\nfd    {fd:?}"
            );
        }
        // Terminal.
        let t = cost.expand_terminal(x, nu);
        assert!(
            (t.value - cost.terminal(x, nu)).abs() <= 1e-12 * (1.0 + t.value.abs()),
            "terminal value"
        );
        let tg: Vec<f64> = (0..nx)
            .map(|j| {
                richardson(
                    |dz| {
                        let mut xs = x.clone();
                        xs[j] += dz;
                        vec![cost.terminal(&xs, nu)]
                    },
                    x[j],
                )[0]
            })
            .collect();
        let err = rel_error(&t.c_x, &tg, 1e-8);
        assert!(
            err < 1e-6,
            "terminal gradient at point {i}: relative error {err:.2e}"
        );
    }

    // Batch value and its backward pass.
    let x: Vec<f64> = points.iter().flat_map(|p| p.0.iter().copied()).collect();
    let u: Vec<f64> = points.iter().flat_map(|p| p.1.iter().copied()).collect();
    let mut values = vec![0.0; m];
    cost.batch_value(&x, &u, &mut values);
    for (i, (xi, ui)) in points.iter().enumerate() {
        assert!(
            (values[i] - cost.value(xi, ui)).abs() <= 1e-12 * (1.0 + values[i].abs()),
            "batch row {i}"
        );
    }
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let w: Vec<f64> = (0..m).map(|_| rng.random_range(-1.0..1.0)).collect();
    let (mut d_x, mut d_u) = (vec![0.0; m * nx], vec![0.0; m * nu]);
    cost.batch_backward(&x, &u, &w, &mut d_x, &mut d_u);
    let weighted = |xs: &[f64], us: &[f64]| {
        let mut v = vec![0.0; m];
        cost.batch_value(xs, us, &mut v);
        v.iter().zip(&w).map(|(a, b)| a * b).sum::<f64>()
    };
    let mut fd = Vec::new();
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
                    vec![weighted(&xs, &us)]
                },
                at,
            )[0],
        );
    }
    let exact = [d_x, d_u].concat();
    let err = rel_error(&exact, &fd, 1e-8);
    assert!(
        err < 1e-6,
        "batch_backward: relative error {err:.2e}\nexact {exact:?}\nfd    {fd:?}"
    );

    let json = serde_json::to_string(cost).expect("cost does not serialise");
    let back: Box<dyn Cost> =
        serde_json::from_str(&json).unwrap_or_else(|e| panic!("cost does not deserialise: {e}"));
    assert_eq!(
        serde_json::to_string(back.as_ref()).unwrap(),
        json,
        "JSON round trip changed the cost"
    );
}
