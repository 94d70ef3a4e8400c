//! The cart-pole system spec and sample points shared by the cost tests.

#![allow(dead_code)]

use ebpilco_api::kinematics::{ChainJoint, ChainLink, JointMotion, PlanarChain, PlanarPose};
use ebpilco_api::{Bounds, Error, PositionVelocity, SystemSpec};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The cart-pole: `[p, ṗ, θ, θ̇]`, one force input, dt 0.05, bounds ±10.
pub fn cartpole_spec() -> SystemSpec {
    spec_with_inputs(&["u"])
}

/// The cart-pole state with the given input names (for multi-input checks).
pub fn spec_with_inputs(inputs: &[&str]) -> SystemSpec {
    let spec = SystemSpec {
        state_names: ["p", "p_dot", "theta", "theta_dot"].map(String::from).to_vec(),
        input_names: inputs.iter().map(|s| s.to_string()).collect(),
        dt: 0.05,
        input_bounds: vec![Bounds::symmetric(10.0); inputs.len()],
        angles: vec![2],
        position_velocity: vec![
            PositionVelocity {
                position: 0,
                velocity: 1,
            },
            PositionVelocity {
                position: 2,
                velocity: 3,
            },
        ],
        chain: Some(cartpole_chain(0.5)),
    };
    spec.check().expect("test spec is valid");
    spec
}

/// A cart sliding along x (state 0) carrying a hinged pole (state 2, θ = 0 hanging
/// down, +θ toward +x) with a `tip` link `length` below the hinge.
pub fn cartpole_chain(length: f64) -> PlanarChain {
    PlanarChain {
        joints: vec![
            ChainJoint {
                name: "cart".into(),
                parent: None,
                origin: PlanarPose::default(),
                motion: JointMotion::Slide { axis: [1.0, 0.0] },
                state: 0,
            },
            ChainJoint {
                name: "pole".into(),
                parent: Some(0),
                origin: PlanarPose::default(),
                motion: JointMotion::Turn { sign: 1.0 },
                state: 2,
            },
        ],
        links: vec![ChainLink {
            name: "tip".into(),
            joint: Some(1),
            pose: PlanarPose {
                x: 0.0,
                z: -length,
                angle: 0.0,
            },
        }],
    }
}

/// Points spread over the state space, every entry at least 0.05 away from 0 (the
/// kink of `|θ|`), θ on both sides of 0 and beyond ±π, inputs inside the bounds.
pub fn sample_points(nu: usize, n: usize, seed: u64) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut away_from_zero = |lo: f64, hi: f64| {
        let v: f64 = rng.random_range(lo..hi);
        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        sign * v
    };
    (0..n)
        .map(|_| {
            let x = vec![
                away_from_zero(0.05, 1.5),
                away_from_zero(0.05, 3.0),
                away_from_zero(0.05, 4.5),
                away_from_zero(0.05, 8.0),
            ];
            let u = (0..nu).map(|_| away_from_zero(0.05, 10.0)).collect();
            (x, u)
        })
        .collect()
}

/// The config key an [`Error::Invalid`] names (panics on other errors).
pub fn invalid_key(e: Error) -> String {
    match e {
        Error::Invalid { what, .. } => what,
        other => panic!("expected an Invalid error, got {other}"),
    }
}
