//! [`check_policy`].

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::numeric::{rel_error, richardson};
use crate::policy::{Dropout, Policy};

/// Checks the [`Policy`] contract of an initialised, differentiable `policy` at the
/// measured states `states` (one row each, `nx` entries) and step `t`:
/// - `act_batch` without dropout equals `act` row by row;
/// - `backward` matches Richardson-extrapolated central differences of a random
///   weighting of the batched actions, with respect to the states and to every
///   parameter (norm-wise relative error below 1e-6), also under a fixed dropout mask
///   (the same seed gives the same mask);
/// - `set_parameters(parameters())` changes nothing and a wrong length is an error;
/// - a JSON round trip keeps the actions.
pub fn check_policy(policy: &mut dyn Policy, states: &[Vec<f64>], nu: usize, t: usize) {
    let m = states.len();
    assert!(m > 0, "no states to check at");
    let nx = states[0].len();
    let x: Vec<f64> = states.iter().flatten().copied().collect();
    let theta = policy.parameters();
    let mut tape = policy.new_tape(m).expect("new_tape failed");
    let mut u = vec![0.0; m * nu];
    policy
        .act_batch(&x, t, None, &mut tape, &mut u)
        .expect("act_batch failed");
    for (i, xi) in states.iter().enumerate() {
        let mut ui = vec![0.0; nu];
        policy.act(xi, t, &mut ui).expect("act failed");
        for k in 0..nu {
            assert!(
                (ui[k] - u[i * nu + k]).abs() <= 1e-12 * (1.0 + ui[k].abs()),
                "row {i}: act {ui:?} vs batch {:?}",
                &u[i * nu..(i + 1) * nu]
            );
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let w: Vec<f64> = (0..m * nu).map(|_| rng.random_range(-1.0..1.0)).collect();
    for dropout in [None, Some(0.25)] {
        let forward = |p: &mut dyn Policy, xs: &[f64], tape: &mut crate::Tape| -> f64 {
            let mut out = vec![0.0; m * nu];
            let mut mask_rng = ChaCha8Rng::seed_from_u64(21);
            let d = dropout.map(|p| Dropout {
                p,
                rng: &mut mask_rng,
            });
            p.act_batch(xs, t, d, tape, &mut out).unwrap();
            out.iter().zip(&w).map(|(a, b)| a * b).sum()
        };
        forward(policy, &x, &mut tape);
        let (mut d_x, mut d_theta) = (vec![0.0; m * nx], vec![0.0; theta.len()]);
        policy
            .backward(&mut tape, &w, &mut d_x, &mut d_theta)
            .expect("backward failed");
        let mut scratch = policy.new_tape(m).unwrap();
        let fd_x: Vec<f64> = (0..m * nx)
            .map(|k| {
                richardson(
                    |dz| {
                        let mut xs = x.clone();
                        xs[k] += dz;
                        vec![forward(policy, &xs, &mut scratch)]
                    },
                    x[k],
                )[0]
            })
            .collect();
        let e = rel_error(&d_x, &fd_x, 1e-8);
        assert!(
            e < 1e-6,
            "d/dx (dropout {dropout:?}): relative error {e:.2e}\nexact {d_x:?}\nfd    {fd_x:?}"
        );
        let mut fd_theta = Vec::with_capacity(theta.len());
        for k in 0..theta.len() {
            fd_theta.push(
                richardson(
                    |dz| {
                        let mut th = theta.clone();
                        th[k] += dz;
                        policy.set_parameters(&th).unwrap();
                        let v = forward(policy, &x, &mut scratch);
                        policy.set_parameters(&theta).unwrap();
                        vec![v]
                    },
                    theta[k],
                )[0],
            );
        }
        let e = rel_error(&d_theta, &fd_theta, 1e-8);
        assert!(e < 1e-6, "d/dθ (dropout {dropout:?}): relative error {e:.2e}");
    }
    policy.set_parameters(&theta).unwrap();
    assert_eq!(
        policy.parameters(),
        theta,
        "set_parameters(parameters()) changed the parameters"
    );
    if !theta.is_empty() {
        assert!(
            policy.set_parameters(&theta[1..]).is_err(),
            "set_parameters accepted a short vector"
        );
    }
    let json = serde_json::to_string(&*policy).expect("policy does not serialise");
    let back: Box<dyn Policy> =
        serde_json::from_str(&json).unwrap_or_else(|e| panic!("policy does not deserialise: {e}"));
    let (mut a, mut b) = (vec![0.0; nu], vec![0.0; nu]);
    policy.act(&states[0], t, &mut a).unwrap();
    back.act(&states[0], t, &mut b).unwrap();
    assert_eq!(a, b, "the deserialised policy acts differently");
}
