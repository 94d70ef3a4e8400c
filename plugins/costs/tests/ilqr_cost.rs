//! IlqrCost: derivatives against finite differences, values against the paper's
//! formula, the terminal form and config checks.

mod common;

use std::f64::consts::PI;

use common::{cartpole_spec, invalid_key, sample_points, spec_with_inputs};
use ebpilco_api::Cost;
use ebpilco_api::testing::check_cost;
use ebpilco_costs::IlqrCost;

#[test]
fn conforms_to_the_cost_contract() {
    let spec = cartpole_spec();
    let mut points = sample_points(1, 8, 11);
    points.push((vec![0.1, 0.2, 3.0, -0.3], vec![1.0]));
    points.push((vec![0.0, 0.0, PI, 0.0], vec![0.0]));
    check_cost(&IlqrCost::paper_cartpole(), &spec, &points);
}

#[test]
fn conforms_with_a_distinct_terminal_cost_and_two_inputs() {
    let cost = IlqrCost {
        target: vec![0.5, 0.0, -1.0, 0.2],
        q: vec![1.0, 2.0, 1.5, 3.0],
        q_final: Some(vec![1.2, 3.0, 2.0, 5.0]),
        r_squashed: vec![0.1, 0.02],
    };
    check_cost(&cost, &spec_with_inputs(&["u1", "u2"]), &sample_points(2, 6, 12));
}

#[test]
fn values_follow_the_paper() {
    let cost = IlqrCost::paper_cartpole();
    let x_d = [0.0, 0.0, PI, 0.0];
    assert_eq!(cost.value(&x_d, &[0.0]), 0.0);
    assert_eq!(cost.terminal(&x_d, 1), 0.0);
    // One q_i away in a single entry: exponent 1.
    for (i, q) in [2.0, 100.0, 6.0, 100.0].iter().enumerate() {
        let mut x = x_d;
        x[i] += q;
        let c = cost.value(&x, &[0.0]);
        assert!((c - (1.0 - (-1.0f64).exp())).abs() < 1e-15, "entry {i}: {c}");
    }
    // The input term ½ R̃ ũ² with R̃ = 1e-3.
    let c = cost.value(&x_d, &[4.0]);
    assert!((c - 0.5e-3 * 16.0).abs() < 1e-15, "{c}");
    // A general point against the formula written out.
    let (x, u) = ([0.3, -1.2, 2.0, 4.0], [-3.0]);
    let w = (0.3f64 / 2.0).powi(2)
        + (1.2f64 / 100.0).powi(2)
        + ((2.0 - PI) / 6.0).powi(2)
        + (4.0f64 / 100.0).powi(2);
    let want = 1.0 - (-w).exp() + 0.5e-3 * 9.0;
    assert!((cost.value(&x, &u) - want).abs() < 1e-15);
    // Terminal: no input term; with the default q_final = q the same state part.
    assert!((cost.terminal(&x, 1) - (1.0 - (-w).exp())).abs() < 1e-15);
}

#[test]
fn angles_are_not_wrapped() {
    // θ = −π is 2π away from the target, not at it: one basin only.
    let cost = IlqrCost::paper_cartpole();
    let c = cost.value(&[0.0, 0.0, -PI, 0.0], &[0.0]);
    let want = 1.0 - (-(2.0 * PI / 6.0).powi(2)).exp();
    assert!((c - want).abs() < 1e-15, "{c} vs {want}");
    assert!(c > 0.6);
}

#[test]
fn the_terminal_cost_uses_q_final() {
    let cost = IlqrCost {
        q_final: Some(vec![1.0, 50.0, 3.0, 50.0]),
        ..IlqrCost::paper_cartpole()
    };
    let x = [0.5, 0.0, PI, 0.0];
    let t = cost.terminal(&x, 1);
    assert!((t - (1.0 - (-0.25f64).exp())).abs() < 1e-15, "{t}");
    let r = cost.value(&x, &[0.0]);
    assert!((r - (1.0 - (-0.0625f64).exp())).abs() < 1e-15, "{r}");
    let e = cost.expand_terminal(&x, 1);
    assert!(e.c_u.is_empty() && e.c_uu.is_empty() && e.c_ux.is_empty());
    assert_eq!(e.value, t);
}

#[test]
fn bad_configs_name_their_key() {
    let spec = cartpole_spec();
    assert!(IlqrCost::paper_cartpole().clone().bind(&spec).is_ok());
    let base = IlqrCost::paper_cartpole();
    let cases: Vec<(IlqrCost, &str)> = vec![
        (
            IlqrCost {
                target: vec![0.0, PI],
                ..base.clone()
            },
            "target",
        ),
        (
            IlqrCost {
                target: vec![0.0, 0.0, f64::INFINITY, 0.0],
                ..base.clone()
            },
            "target",
        ),
        (
            IlqrCost {
                q: vec![2.0, 100.0, 6.0],
                ..base.clone()
            },
            "q",
        ),
        (
            IlqrCost {
                q: vec![2.0, 0.0, 6.0, 100.0],
                ..base.clone()
            },
            "q",
        ),
        (
            IlqrCost {
                q_final: Some(vec![1.0; 5]),
                ..base.clone()
            },
            "q_final",
        ),
        (
            IlqrCost {
                q_final: Some(vec![1.0, 1.0, -1.0, 1.0]),
                ..base.clone()
            },
            "q_final",
        ),
        (
            IlqrCost {
                r_squashed: vec![1e-3, 1e-3],
                ..base.clone()
            },
            "r_squashed",
        ),
        (
            IlqrCost {
                r_squashed: vec![-1e-3],
                ..base.clone()
            },
            "r_squashed",
        ),
    ];
    for (cost, key) in cases {
        let err = cost.clone().bind(&spec).expect_err(&format!("{cost:?} accepted"));
        assert_eq!(invalid_key(err), key, "{cost:?}");
    }
}
