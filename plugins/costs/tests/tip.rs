//! TipCost: derivatives against finite differences on the cart-pole and on a
//! three-joint chain, PILCO's closed-form cart-pole cost reproduced to 1e-12, and
//! bind errors.

mod common;

use std::f64::consts::PI;

use common::{cartpole_chain, cartpole_spec, invalid_key, sample_points};
use ebpilco_api::kinematics::{ChainJoint, ChainLink, JointMotion, PlanarChain, PlanarPose};
use ebpilco_api::testing::check_cost;
use ebpilco_api::{Bounds, Cost, SystemSpec};
use ebpilco_costs::TipCost;

const UPRIGHT: [f64; 4] = [0.0, 0.0, PI, 0.0];

fn bound(cost: TipCost, spec: &SystemSpec) -> TipCost {
    let mut cost = cost;
    cost.bind(spec).unwrap();
    cost
}

/// PILCO's cart-pole cost in closed form: `d² = p² + 2 p L sinθ + 2 L² (1 + cosθ)`.
fn pilco_closed_form(x: &[f64], length: f64, width: f64) -> f64 {
    let (p, l) = (x[0], length);
    let d2 = p * p + 2.0 * p * l * x[2].sin() + 2.0 * l * l * (1.0 + x[2].cos());
    1.0 - (-0.5 * d2 / (width * width)).exp()
}

/// Points where the narrow cost (σ = 0.25 m) is not yet flat, so the gradient stays
/// far above finite-difference noise.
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
fn the_cartpole_case_is_pilcos_cost_to_round_off() {
    let spec = cartpole_spec();
    let cost = bound(TipCost::new("tip", UPRIGHT.to_vec(), 0.25), &spec);
    for (x, u) in sample_points(1, 200, 23)
        .into_iter()
        .chain(points_near_upright(50, 24))
    {
        let want = pilco_closed_form(&x, 0.5, 0.25);
        assert!((cost.value(&x, &u) - want).abs() < 1e-12, "at {x:?}");
        assert_eq!(cost.terminal(&x, 1), cost.value(&x, &u));
    }
    // Upright either way round is the goal; hanging down is 2 L = 1 m away.
    assert!(cost.value(&[0.0, 3.0, -PI, -1.0], &[7.0]).abs() < 1e-30);
    let down = cost.value(&[0.0; 4], &[0.0]);
    assert!((down - (1.0 - (-8.0f64).exp())).abs() < 1e-15, "{down}");
    // A tip one width away sideways: c = 1 − e^{−½}.
    let c = cost.value(&[0.25, 0.0, PI, 0.0], &[0.0]);
    assert!((c - (1.0 - (-0.5f64).exp())).abs() < 1e-15, "{c}");
}

#[test]
fn conforms_to_the_cost_contract_on_the_cartpole() {
    let spec = cartpole_spec();
    let mut points = points_near_upright(8, 21);
    points.push((UPRIGHT.to_vec(), vec![0.0]));
    points.push((vec![0.05, 0.1, 3.0, -0.2], vec![2.0]));
    check_cost(&TipCost::new("tip", UPRIGHT.to_vec(), 0.25), &spec, &points);
}

/// A cart carrying a two-link arm: the cart-pole chain with a second, tilted hinge
/// of the other sign at the first link's end, and the tip 0.4 m beyond it.
fn arm_spec() -> SystemSpec {
    let mut chain: PlanarChain = cartpole_chain(0.5);
    chain.joints.push(ChainJoint {
        name: "elbow".into(),
        parent: Some(1),
        origin: PlanarPose {
            x: 0.0,
            z: -0.5,
            angle: 0.2,
        },
        motion: JointMotion::Turn { sign: -1.0 },
        state: 4,
    });
    chain.links[0] = ChainLink {
        name: "tip".into(),
        joint: Some(2),
        pose: PlanarPose {
            x: 0.0,
            z: -0.4,
            angle: 0.0,
        },
    };
    let spec = SystemSpec {
        state_names: ["p", "p_dot", "a", "a_dot", "b", "b_dot"]
            .map(String::from)
            .to_vec(),
        input_names: vec!["u".into()],
        dt: 0.05,
        input_bounds: vec![Bounds::symmetric(10.0)],
        angles: vec![2, 4],
        position_velocity: vec![],
        chain: Some(chain),
    };
    spec.check().unwrap();
    spec
}

#[test]
fn conforms_to_the_cost_contract_on_a_three_joint_chain() {
    let spec = arm_spec();
    let target = vec![0.0, 0.0, PI, 0.0, 0.2, 0.0];
    let points: Vec<_> = points_near_upright(10, 31)
        .into_iter()
        .map(|(x, u)| {
            let mut y = x.clone();
            y.extend([0.2 + 0.3 * x[3].sin(), 0.5]);
            (y, u)
        })
        .collect();
    check_cost(&TipCost::new("tip", target.clone(), 0.4), &spec, &points);
    // At the target state the cost is zero, whatever the velocities.
    let cost = bound(TipCost::new("tip", target.clone(), 0.4), &spec);
    let mut at = target;
    at[1] = 3.0;
    assert!(cost.value(&at, &[0.0]).abs() < 1e-28);
}

#[test]
fn bad_tables_name_their_key() {
    let spec = cartpole_spec();
    let cases = [
        (TipCost::new("elbow", UPRIGHT.to_vec(), 0.25), "point"),
        (TipCost::new("tip", vec![0.0, PI], 0.25), "target"),
        (TipCost::new("tip", vec![0.0, 0.0, f64::NAN, 0.0], 0.25), "target"),
        (TipCost::new("tip", UPRIGHT.to_vec(), 0.0), "width"),
        (TipCost::new("tip", UPRIGHT.to_vec(), -1.0), "width"),
    ];
    for (mut cost, key) in cases {
        let err = cost.bind(&spec).expect_err(&format!("{cost:?} accepted"));
        assert_eq!(invalid_key(err), key, "{cost:?}");
    }
    let err = TipCost::new("elbow", UPRIGHT.to_vec(), 0.25)
        .bind(&spec)
        .unwrap_err();
    assert!(err.to_string().contains("links: tip"), "{err}");
    let mut no_chain = spec.clone();
    no_chain.chain = None;
    let err = TipCost::new("tip", UPRIGHT.to_vec(), 0.25)
        .bind(&no_chain)
        .unwrap_err();
    assert!(err.to_string().contains("no kinematic chain"), "{err}");
}
