//! SaturatingCost: derivatives against finite differences, values against the
//! MC-PILCO cart-pole cost written out by hand, and config checks.

mod common;

use std::f64::consts::PI;

use common::{cartpole_spec, invalid_key, sample_points, spec_with_inputs};
use ebpilco_api::Cost;
use ebpilco_api::testing::check_cost;
use ebpilco_costs::SaturatingCost;

/// MC-PILCO's cost, `1 − exp(−(|θ| − π)²/9 − p²)`.
fn mc_pilco(x: &[f64]) -> f64 {
    1.0 - (-((x[2].abs() - PI).powi(2)) / 9.0 - x[0] * x[0]).exp()
}

#[test]
fn conforms_to_the_cost_contract() {
    let spec = cartpole_spec();
    let mut points = sample_points(1, 8, 1);
    // Near the target, where the Hessian of the exponent dominates, on both sides.
    points.push((vec![0.1, 0.2, 3.0, -0.3], vec![1.0]));
    points.push((vec![-0.1, 0.2, -3.3, 0.3], vec![-1.0]));
    check_cost(&SaturatingCost::mc_pilco_cartpole(), &spec, &points);
}

#[test]
fn conforms_with_general_entries_and_several_inputs() {
    // Repeated entries, a plain and an absolute comparison of the same state, every
    // state entry used.
    let cost = SaturatingCost {
        entries: vec![1, 3, 0, 0, 2],
        target: vec![0.5, -1.0, 0.2, 0.7, 1.0],
        lengthscales: vec![2.0, 4.0, 1.5, 0.8, 2.5],
        absolute: vec![false, true, false, true, false],
    };
    let spec = spec_with_inputs(&["u1", "u2"]);
    check_cost(&cost, &spec, &sample_points(2, 6, 2));
}

#[test]
fn default_is_the_mc_pilco_cart_pole_cost() {
    let cost = SaturatingCost::mc_pilco_cartpole();
    for (x, u) in sample_points(1, 20, 3) {
        let c = cost.value(&x, &u);
        assert!((c - mc_pilco(&x)).abs() < 1e-15, "{c} vs {}", mc_pilco(&x));
    }
    // Zero at both upright positions, whatever the velocities and the input.
    assert_eq!(cost.value(&[0.0, 1.0, PI, -2.0], &[5.0]), 0.0);
    assert_eq!(cost.value(&[0.0, 0.0, -PI, 0.0], &[0.0]), 0.0);
    // Hanging down at the origin: 1 − exp(−π²/9) = 0.66599...
    let down = cost.value(&[0.0; 4], &[0.0]);
    assert!((down - (1.0 - (-PI * PI / 9.0).exp())).abs() < 1e-15);
    assert!((down - 0.666_002_8).abs() < 1e-6, "{down}");
    // One lengthscale off in p only: 1 − 1/e.
    let off = cost.value(&[1.0, 0.0, PI, 0.0], &[0.0]);
    assert!((off - (1.0 - (-1.0f64).exp())).abs() < 1e-15);
    // The terminal cost is the same function.
    let x = [0.3, -0.2, 2.0, 1.0];
    assert_eq!(cost.terminal(&x, 1), cost.value(&x, &[0.0]));
}

#[test]
fn the_kink_of_the_absolute_value_has_zero_gradient() {
    let cost = SaturatingCost::mc_pilco_cartpole();
    let e = cost.expand(&[0.5, 0.0, 0.0, 0.0], &[0.0]);
    assert_eq!(e.c_x[2], 0.0, "sign(0) = 0 at θ = 0");
    assert!(e.c_x[0] > 0.0);
    // The exponent's curvature there is 2/ℓ², as on both sides of the kink; the
    // gradient term of ∇²c vanishes with the gradient.
    let g = PI * PI / 9.0 + 0.25;
    let want = (-g).exp() * 2.0 / 9.0;
    assert!(
        (e.c_xx[2 * 4 + 2] - want).abs() < 1e-15,
        "{} vs {want}",
        e.c_xx[2 * 4 + 2]
    );
}

#[test]
fn batch_backward_adds_to_its_outputs() {
    let cost = SaturatingCost::mc_pilco_cartpole();
    let points = sample_points(1, 3, 4);
    let x: Vec<f64> = points.iter().flat_map(|p| p.0.clone()).collect();
    let u: Vec<f64> = points.iter().flat_map(|p| p.1.clone()).collect();
    let (mut d_x, mut d_u) = (vec![1.0; 12], vec![2.0; 3]);
    cost.batch_backward(&x, &u, &[1.0, -0.5, 2.0], &mut d_x, &mut d_u);
    for (p, w) in [1.0, -0.5, 2.0].iter().enumerate() {
        let e = cost.expand(&points[p].0, &points[p].1);
        for i in 0..4 {
            assert!((d_x[p * 4 + i] - (1.0 + w * e.c_x[i])).abs() < 1e-14);
        }
    }
    assert_eq!(d_u, vec![2.0; 3], "the input gradient is zero");
}

#[test]
fn bad_configs_name_their_key() {
    let spec = cartpole_spec();
    assert!(SaturatingCost::mc_pilco_cartpole().clone().bind(&spec).is_ok());
    let base = SaturatingCost::mc_pilco_cartpole();
    let cases: Vec<(SaturatingCost, &str)> = vec![
        (
            SaturatingCost {
                entries: vec![],
                target: vec![],
                lengthscales: vec![],
                absolute: vec![],
            },
            "entries",
        ),
        (
            SaturatingCost {
                entries: vec![2, 4],
                ..base.clone()
            },
            "entries",
        ),
        (
            SaturatingCost {
                target: vec![PI],
                ..base.clone()
            },
            "target",
        ),
        (
            SaturatingCost {
                target: vec![PI, f64::NAN],
                ..base.clone()
            },
            "target",
        ),
        (
            SaturatingCost {
                lengthscales: vec![3.0, 0.0],
                ..base.clone()
            },
            "lengthscales",
        ),
        (
            SaturatingCost {
                lengthscales: vec![-3.0, 1.0],
                ..base.clone()
            },
            "lengthscales",
        ),
        (
            SaturatingCost {
                lengthscales: vec![3.0, 1.0, 1.0],
                ..base.clone()
            },
            "lengthscales",
        ),
        (
            SaturatingCost {
                absolute: vec![true],
                ..base.clone()
            },
            "absolute",
        ),
    ];
    for (cost, key) in cases {
        let err = cost.clone().bind(&spec).expect_err(&format!("{cost:?} accepted"));
        assert_eq!(invalid_key(err), key, "{cost:?}");
    }
}
