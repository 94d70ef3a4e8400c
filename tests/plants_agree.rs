//! The two cart-poles — the analytic ODE and rapier's multibody from
//! `models/cartpole/cartpole.urdf` — with the shipped default solver settings agree
//! to 1e-2 on every state component over 3 s of a sine and of a seeded random input.

use ebpilco::PlantTable;
use ebpilco::api::rollout;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn max_deviation(inputs: &[Vec<f64>]) -> [f64; 4] {
    let mut ode = PlantTable::load("models/cartpole/simulate.toml".as_ref()).unwrap();
    let mut urdf = PlantTable::load("models/cartpole/simulate-rapier.toml".as_ref()).unwrap();
    assert_eq!(ode.spec().state_names, urdf.spec().state_names);
    assert_eq!(ode.spec().input_names, urdf.spec().input_names);
    assert_eq!(ode.spec().input_bounds, urdf.spec().input_bounds);
    let a = rollout(ode.as_mut(), &[0.0; 4], inputs).unwrap();
    let b = rollout(urdf.as_mut(), &[0.0; 4], inputs).unwrap();
    let mut worst = [0.0f64; 4];
    for (x, y) in a.iter().zip(&b) {
        for i in 0..4 {
            worst[i] = worst[i].max((x[i] - y[i]).abs());
        }
    }
    worst
}

#[test]
fn ode_and_urdf_cart_poles_agree_to_1e_2() {
    let sine: Vec<Vec<f64>> = (0..60)
        .map(|k| vec![10.0 * (2.0 * 0.05 * k as f64).sin()])
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let random: Vec<Vec<f64>> = (0..60).map(|_| vec![rng.random_range(-10.0..10.0)]).collect();
    for (name, inputs) in [("sine", &sine), ("random", &random)] {
        let dev = max_deviation(inputs);
        println!("{name}: max |ODE − rapier| over 3 s [p, p_dot, theta, theta_dot] = {dev:?}");
        assert!(dev.iter().all(|&d| d < 1e-2), "{name}: {dev:?}");
    }
}

/// The kinematic chain rapier's plant reads from the URDF puts the pole's `tip` where
/// the ODE's chain (built from its parameters) does, so tip costs and conditions mean
/// the same on both plants.
#[test]
fn urdf_and_ode_chains_put_the_tip_at_the_same_place() {
    let ode = PlantTable::load("models/cartpole/simulate.toml".as_ref())
        .unwrap()
        .spec();
    let urdf = PlantTable::load("models/cartpole/simulate-rapier.toml".as_ref())
        .unwrap()
        .spec();
    let (a, b) = (ode.chain.unwrap(), urdf.chain.unwrap());
    let (ta, tb) = (a.link_index("tip").unwrap(), b.link_index("tip").unwrap());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..100 {
        let x: Vec<f64> = (0..4).map(|_| rng.random_range(-4.0..4.0)).collect();
        let (pa, pb) = (a.link_position(ta, &x), b.link_position(tb, &x));
        assert!(
            (pa[0] - pb[0]).abs() < 1e-12 && (pa[1] - pb[1]).abs() < 1e-12,
            "{pa:?} vs {pb:?} at {x:?}"
        );
        // The tip is the pole's end: pole_length from the cart, at x[0].
        let expect = [x[0] + 0.5 * x[2].sin(), -0.5 * x[2].cos()];
        assert!((pa[0] - expect[0]).abs() < 1e-12 && (pa[1] - expect[1]).abs() < 1e-12);
        assert!((a.link_angle(ta, &x) - b.link_angle(tb, &x)).abs() < 1e-12);
    }
}
