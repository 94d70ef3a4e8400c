//! PilcoTipCost: derivatives against finite differences, the tip distance against
//! plain geometry, and config checks.

mod common;

use std::f64::consts::PI;

use common::{cartpole_spec, invalid_key, sample_points};
use ebpilco_api::Cost;
use ebpilco_api::testing::check_cost;
use ebpilco_costs::PilcoTipCost;

/// Squared distance of the tip of a pole of length `l` hinged on a cart at `p`
/// (θ = 0 hanging down, positive θ moving the tip toward +p) from the upright tip
/// over the origin, `(0, l)`.
fn geometric_squared_distance(p: f64, theta: f64, l: f64) -> f64 {
    let tip = (p + l * theta.sin(), -l * theta.cos());
    tip.0.powi(2) + (tip.1 - l).powi(2)
}

/// Points where the narrow PILCO cost (σ = 0.25 m) is not yet flat: the tip within
/// about 0.6 m of its target, so the gradient stays far above finite-difference noise.
fn points_near_upright(n: usize, seed: u64) -> Vec<(Vec<f64>, Vec<f64>)> {
    sample_points(1, n, seed)
        .into_iter()
        .map(|(mut x, u)| {
            x[0] *= 0.3;
            x[2] = x[2].signum() * PI + 0.25 * x[2];
            (x, u)
        })
        .collect()
}

#[test]
fn conforms_to_the_cost_contract() {
    let spec = cartpole_spec();
    let mut points = points_near_upright(8, 21);
    points.push((vec![0.0, 0.0, PI, 0.0], vec![0.0]));
    points.push((vec![0.05, 0.1, 3.0, -0.2], vec![2.0]));
    check_cost(&PilcoTipCost::default(), &spec, &points);
    // Other indices and sizes.
    let swapped = PilcoTipCost {
        position: 2,
        angle: 0,
        length: 0.8,
        width: 0.4,
    };
    let swapped_points: Vec<_> = points_near_upright(5, 22)
        .into_iter()
        .map(|(mut x, u)| {
            x.swap(0, 2);
            (x, u)
        })
        .collect();
    check_cost(&swapped, &spec, &swapped_points);
}

#[test]
fn zero_at_the_upright_target_and_one_far_away() {
    let cost = PilcoTipCost::default();
    assert_eq!(cost.value(&[0.0, 3.0, PI, -1.0], &[7.0]), 0.0);
    assert!(cost.value(&[0.0, 0.0, -PI, 0.0], &[0.0]).abs() < 1e-30);
    assert!(cost.value(&[0.0, 0.0, 3.0 * PI, 0.0], &[0.0]).abs() < 1e-30);
    // Hanging down: d = 2L = 1 m, c = 1 − exp(−½ · 16) = 1 − e⁻⁸.
    let down = cost.value(&[0.0; 4], &[0.0]);
    assert!((down - (1.0 - (-8.0f64).exp())).abs() < 1e-15, "{down}");
    assert!(cost.value(&[10.0, 0.0, PI, 0.0], &[0.0]) > 1.0 - 1e-12);
}

#[test]
fn the_tip_distance_is_geometric() {
    for cost in [
        PilcoTipCost::default(),
        PilcoTipCost {
            length: 0.7,
            width: 0.3,
            ..PilcoTipCost::default()
        },
    ] {
        for (x, u) in sample_points(1, 30, 23) {
            let d2 = geometric_squared_distance(x[0], x[2], cost.length);
            let got = cost.squared_distance(x[0], x[2]);
            assert!((got - d2).abs() < 1e-12 * (1.0 + d2), "{got} vs {d2} at {x:?}");
            let want = 1.0 - (-0.5 * d2 / cost.width.powi(2)).exp();
            assert!((cost.value(&x, &u) - want).abs() < 1e-12);
            assert_eq!(cost.terminal(&x, 1), cost.value(&x, &u));
        }
    }
    // A tip one width away sideways (pole upright, cart moved by σ): c = 1 − e^{−½}.
    let c = PilcoTipCost::default().value(&[0.25, 0.0, PI, 0.0], &[0.0]);
    assert!((c - (1.0 - (-0.5f64).exp())).abs() < 1e-15, "{c}");
}

#[test]
fn bad_configs_name_their_key() {
    let spec = cartpole_spec();
    assert!(PilcoTipCost::default().check(&spec).is_ok());
    let base = PilcoTipCost::default();
    let cases = [
        (
            PilcoTipCost {
                position: 4,
                ..base.clone()
            },
            "position",
        ),
        (
            PilcoTipCost {
                angle: 9,
                ..base.clone()
            },
            "angle",
        ),
        (
            PilcoTipCost {
                angle: 0,
                ..base.clone()
            },
            "angle",
        ),
        (
            PilcoTipCost {
                length: 0.0,
                ..base.clone()
            },
            "length",
        ),
        (
            PilcoTipCost {
                width: f64::NAN,
                ..base.clone()
            },
            "width",
        ),
        (
            PilcoTipCost {
                width: -0.25,
                ..base.clone()
            },
            "width",
        ),
    ];
    for (cost, key) in cases {
        let err = cost.check(&spec).expect_err(&format!("{cost:?} accepted"));
        assert_eq!(invalid_key(err), key, "{cost:?}");
    }
}
