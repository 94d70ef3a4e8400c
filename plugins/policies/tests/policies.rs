//! Both policies through the conformance kit, and the RBF policy's reference layout.

use ebpilco_api::testing::check_policy;
use ebpilco_api::{Bounds, Policy, PositionVelocity, SystemSpec};
use ebpilco_policies::{RbfPolicy, TimeVaryingLinear};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn cartpole() -> SystemSpec {
    SystemSpec {
        state_names: ["p", "p_dot", "theta", "theta_dot"].map(String::from).to_vec(),
        input_names: vec!["u".into()],
        dt: 0.05,
        input_bounds: vec![Bounds::symmetric(10.0)],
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
        chain: None,
    }
}

fn states() -> Vec<Vec<f64>> {
    vec![
        vec![0.1, -0.3, 0.4, 1.0],
        vec![-0.5, 0.2, 2.9, -0.7],
        vec![0.0, 0.0, -1.2, 2.5],
    ]
}

#[test]
fn rbf_policy_conforms() {
    let mut policy = RbfPolicy {
        basis: 12,
        learned: None,
    };
    policy
        .initialize(&cartpole(), &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    // Larger lengthscales so that every basis function matters at the test states.
    let mut theta = policy.parameters();
    for v in &mut theta[..5] {
        *v = 0.7;
    }
    policy.set_parameters(&theta).unwrap();
    check_policy(&mut policy, &states(), 1, 0);
}

#[test]
fn rbf_policy_has_the_reference_layout_and_bounds() {
    let mut policy = RbfPolicy::default();
    policy
        .initialize(&cartpole(), &mut ChaCha8Rng::seed_from_u64(2))
        .unwrap();
    let p = policy.learned.as_ref().unwrap();
    assert_eq!((p.raw.clone(), p.angles.clone()), (vec![0, 1, 3], vec![2]));
    assert_eq!(
        policy.parameters().len(),
        5 + 200 * 5 + 200,
        "1205 trainable parameters"
    );
    assert!(p.weights.iter().all(|w| w.abs() <= 5.0));
    for i in 0..200 {
        let (c, s) = (p.centres[i * 5 + 3], p.centres[i * 5 + 4]);
        assert!(
            (c * c + s * s - 1.0).abs() < 1e-12,
            "angle centres lie on the unit circle"
        );
    }
    let mut u = [0.0];
    for x in states() {
        policy.act(&x, 0, &mut u).unwrap();
        assert!(u[0].abs() < 10.0);
    }
    assert!(
        RbfPolicy::default().act(&[0.0; 4], 0, &mut u).is_err(),
        "uninitialised policy must refuse"
    );
}

#[test]
fn time_varying_linear_conforms() {
    let mut policy = TimeVaryingLinear {
        states: vec![vec![0.0, 0.0, 0.5, 0.0]],
        raw_inputs: vec![vec![2.0]],
        gains: vec![vec![-1.0, -0.5, 3.0, 0.2]],
        bounds: vec![Bounds::symmetric(10.0)],
        squash: true,
    };
    check_policy(&mut policy, &states(), 1, 0);
}

#[test]
fn rbf_policy_scales_centres_by_their_lengthscale() {
    let mut policy = RbfPolicy {
        basis: 3,
        learned: None,
    };
    policy
        .initialize(&cartpole(), &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap();
    let mut theta = policy.parameters();
    let log_l = [0.0, -1.0, 0.5, 2.0, -2.0];
    theta[..5].copy_from_slice(&log_l);
    policy.set_parameters(&theta).unwrap();
    let mut scales = vec![1.0; theta.len()];
    policy.parameter_scales(&mut scales);
    // Layout: 5 log-lengthscales, 3 × 5 centres, 3 weights.
    assert!(scales[..5].iter().chain(&scales[20..]).all(|s| *s == 1.0));
    for (k, s) in scales[5..20].iter().enumerate() {
        assert!((s - f64::exp(log_l[k % 5])).abs() < 1e-15, "centre {k}: {s}");
    }
}

/// An edited policy file is refused on load, naming the key, instead of panicking
/// (an index out of range) the first time the policy acts.
#[test]
fn policy_files_are_checked_on_load() {
    let mut rbf = RbfPolicy {
        basis: 3,
        learned: None,
    };
    rbf.initialize(&cartpole(), &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let good = serde_json::to_value(&rbf as &dyn Policy).unwrap();
    assert!(serde_json::from_value::<Box<dyn Policy>>(good.clone()).is_ok());
    let broken = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut v = good.clone();
        edit(&mut v);
        serde_json::from_value::<Box<dyn Policy>>(v)
            .unwrap_err()
            .to_string()
    };
    let err = broken(&|v| v["learned"]["centres"].as_array_mut().unwrap().truncate(14));
    assert!(
        err.contains("RbfPolicy `learned.centres`") && err.contains("15"),
        "{err}"
    );
    let err = broken(&|v| v["basis"] = 4.into());
    assert!(
        err.contains("`learned.centres`"),
        "basis and centres disagree: {err}"
    );
    let err = broken(&|v| v["learned"]["raw"][0] = 7.into());
    assert!(err.contains("state index 7 is out of range for nx = 4"), "{err}");
    let err = broken(&|v| v["learned"]["bounds"][0]["lower"] = 20.0.into());
    assert!(
        err.contains("learned.bounds[0]") && err.contains("lower < upper"),
        "{err}"
    );

    let tvl = TimeVaryingLinear {
        states: vec![vec![0.0; 4]; 2],
        raw_inputs: vec![vec![1.0]; 2],
        gains: vec![vec![0.5; 4]; 2],
        bounds: vec![Bounds::symmetric(10.0)],
        squash: true,
    };
    let good = serde_json::to_value(&tvl as &dyn Policy).unwrap();
    assert!(serde_json::from_value::<Box<dyn Policy>>(good.clone()).is_ok());
    let mut v = good.clone();
    v["gains"][1].as_array_mut().unwrap().pop();
    let err = serde_json::from_value::<Box<dyn Policy>>(v)
        .unwrap_err()
        .to_string();
    assert!(err.contains("TimeVaryingLinear `gains[1]`"), "{err}");
    let mut v = good;
    v["raw_inputs"] = serde_json::json!([]);
    let err = serde_json::from_value::<Box<dyn Policy>>(v)
        .unwrap_err()
        .to_string();
    assert!(err.contains("at least one step"), "{err}");
}
