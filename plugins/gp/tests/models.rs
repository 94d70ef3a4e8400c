//! Both GP models against independent truth: the conformance kit (finite
//! differences), a dense closed-form posterior, and ill-posed data.

use ebpilco_api::model::predict_one;
use ebpilco_api::observer::Silent;
use ebpilco_api::testing::check_dynamics_model;
use ebpilco_api::{Bounds, DynamicsModel, PositionVelocity, SystemSpec, Transitions};
use ebpilco_gp::{FullStateGp, GpConfig, SeArd, Sod, SodMode, SpeedIntegrationGp};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A torque-driven pendulum (angle q, θ = 0 down) plus a cart-like free mass: 4 states.
fn spec() -> SystemSpec {
    SystemSpec {
        state_names: ["p", "p_dot", "q", "q_dot"].map(String::from).to_vec(),
        input_names: vec!["u".into()],
        dt: 0.05,
        input_bounds: vec![Bounds::symmetric(3.0)],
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
    }
}

fn step(x: &[f64], u: f64) -> Vec<f64> {
    let dt = 0.05;
    let a_p = u - 0.2 * x[1];
    let a_q = -9.81 * x[2].sin() - 0.1 * x[3] + 4.0 * u * x[2].cos();
    vec![
        x[0] + dt * x[1] + 0.5 * dt * dt * a_p,
        x[1] + dt * a_p,
        x[2] + dt * x[3] + 0.5 * dt * dt * a_q,
        x[3] + dt * a_q,
    ]
}

fn data(seed: u64, steps: usize, noise: f64) -> Transitions {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = vec![0.0, 0.0, 0.3, 0.0];
    let mut states = vec![x.clone()];
    let mut inputs = Vec::new();
    for _ in 0..steps {
        let u = rng.random_range(-3.0..3.0);
        x = step(&x, u);
        states.push(x.clone());
        inputs.push(vec![u]);
    }
    let noisy: Vec<Vec<f64>> = states
        .iter()
        .map(|s| {
            s.iter()
                .map(|v| v + noise * rng.random_range(-1.7..1.7))
                .collect()
        })
        .collect();
    let mut t = Transitions::default();
    t.push_trajectory(&noisy, &inputs);
    t
}

fn check_points(d: &Transitions) -> Vec<(Vec<f64>, Vec<f64>)> {
    [3, 17, 41]
        .iter()
        .map(|&i| {
            (
                d.states[i].iter().map(|v| v + 0.05).collect(),
                vec![d.inputs[i][0] * 0.9],
            )
        })
        .collect()
}

#[test]
fn speed_integration_gp_conforms() {
    let d = data(1, 60, 0.01);
    let mut model = SpeedIntegrationGp::default();
    let report = model.fit(&spec(), &d, &mut Silent).unwrap();
    assert_eq!(report.outputs.len(), 2);
    assert_eq!(report.outputs[0].name, "delta p_dot");
    assert_eq!(model.noise_sources(), vec![1, 1, 3, 3]);
    check_dynamics_model(&model, &check_points(&d));
}

#[test]
fn full_state_gp_conforms() {
    let d = data(2, 60, 0.01);
    let mut model = FullStateGp::default();
    let report = model.fit(&spec(), &d, &mut Silent).unwrap();
    assert_eq!(report.outputs.len(), 4);
    check_dynamics_model(&model, &check_points(&d));
}

#[test]
fn sod_model_conforms_and_keeps_fewer_points() {
    let d = data(3, 120, 0.01);
    // The reference's threshold: half the trained noise std.
    let config = GpConfig {
        sod: Some(Sod {
            threshold: 0.5,
            mode: SodMode::Relative,
        }),
        ..Default::default()
    };
    let mut model = SpeedIntegrationGp::new(config).unwrap();
    let report = model.fit(&spec(), &d, &mut Silent).unwrap();
    for o in &report.outputs {
        assert!(o.points_kept < o.points && o.points_kept > 5, "{o:?}");
    }
    check_dynamics_model(&model, &check_points(&d));
}

/// The posterior mean and variance written as dense linear algebra on the original
/// (unscaled) features, solved by Gaussian elimination with partial pivoting.
fn dense_posterior(z: &[Vec<f64>], y: &[f64], h: &SeArd, q: &[f64]) -> (f64, f64) {
    let n = z.len();
    let k = |a: &[f64], b: &[f64]| {
        let e: f64 = a
            .iter()
            .zip(b)
            .zip(&h.lengthscales)
            .map(|((x, y), l)| (x - y).powi(2) / (l * l))
            .sum();
        h.signal_std.powi(2) * (-e).exp()
    };
    let kq: Vec<f64> = z.iter().map(|zi| k(zi, q)).collect();
    // Augmented system Γ [a | b] = [y | k*].
    let mut m: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            let mut row: Vec<f64> = (0..n).map(|j| k(&z[i], &z[j])).collect();
            row[i] += h.noise_std.powi(2);
            row.push(y[i]);
            row.push(kq[i]);
            row
        })
        .collect();
    for c in 0..n {
        let piv = (c..n)
            .max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs()))
            .unwrap();
        m.swap(c, piv);
        for r in c + 1..n {
            let f = m[r][c] / m[c][c];
            for j in c..n + 2 {
                m[r][j] -= f * m[c][j];
            }
        }
    }
    let mut sol = vec![[0.0; 2]; n];
    for r in (0..n).rev() {
        for s in 0..2 {
            let acc: f64 = (r + 1..n).map(|j| m[r][j] * sol[j][s]).sum();
            sol[r][s] = (m[r][n + s] - acc) / m[r][r];
        }
    }
    let mean: f64 = kq.iter().zip(&sol).map(|(a, s)| a * s[0]).sum();
    let var = k(q, q) - kq.iter().zip(&sol).map(|(a, s)| a * s[1]).sum::<f64>();
    (mean, var)
}

#[test]
fn fixed_hyperparameters_match_the_dense_closed_form_to_1e_9() {
    let d = data(4, 60, 0.01);
    let ls = vec![1.3, 2.0, 0.7, 0.9, 1.1, 2.5];
    let config = GpConfig {
        lengthscales: Some(ls.clone()),
        signal_std: Some(0.8),
        noise_std: Some(0.05),
        train: false,
        ..Default::default()
    };
    let mut model = FullStateGp::new(config).unwrap();
    let report = model.fit(&spec(), &d, &mut Silent).unwrap();
    assert_eq!(report.outputs[0].iterations, 0);
    let h = SeArd {
        lengthscales: ls,
        signal_std: 0.8,
        noise_std: 0.05,
    };
    // Features as the docs define them: p, p_dot, q_dot, sin q, cos q, u.
    let feat = |x: &[f64], u: &[f64]| vec![x[0], x[1], x[3], x[2].sin(), x[2].cos(), u[0]];
    let z: Vec<Vec<f64>> = d.states.iter().zip(&d.inputs).map(|(x, u)| feat(x, u)).collect();
    let mut worst = 0.0f64;
    for (x, u) in check_points(&d) {
        let (mean, var) = predict_one(&model, &x, &u).unwrap();
        for i in 0..4 {
            let y: Vec<f64> = d
                .states
                .iter()
                .zip(&d.next_states)
                .map(|(a, b)| b[i] - a[i])
                .collect();
            let (m_ref, v_ref) = dense_posterior(&z, &y, &h, &feat(&x, &u));
            worst = worst
                .max((mean[i] - x[i] - m_ref).abs())
                .max((var[i] - v_ref).abs());
        }
    }
    println!("max deviation from the dense posterior: {worst:.2e}");
    assert!(worst < 1e-9, "deviation {worst:.3e}");
}

#[test]
fn nearly_singular_gram_gives_a_finite_model_or_a_typed_error() {
    let mut d = data(5, 30, 0.0);
    // Every transition three times, noise-free targets, tiny noise bound.
    for _ in 0..2 {
        for i in 0..30 {
            d.states.push(d.states[i].clone());
            d.inputs.push(d.inputs[i].clone());
            d.next_states.push(d.next_states[i].clone());
        }
    }
    for config in [
        GpConfig {
            min_noise_std: 1e-9,
            ..Default::default()
        },
        GpConfig {
            lengthscales: Some(vec![50.0; 6]),
            signal_std: Some(10.0),
            noise_std: Some(1e-9),
            min_noise_std: 1e-9,
            train: false,
            ..Default::default()
        },
    ] {
        let mut model = SpeedIntegrationGp::new(config).unwrap();
        match model.fit(&spec(), &d, &mut Silent) {
            Ok(report) => {
                for o in &report.outputs {
                    assert!(o.hyperparameters.iter().all(|(_, v)| v.is_finite()), "{o:?}");
                }
                let (mean, var) = predict_one(&model, &d.states[7], &d.inputs[7]).unwrap();
                assert!(mean.iter().chain(&var).all(|v| v.is_finite()), "{mean:?} {var:?}");
            }
            Err(e) => {
                let text = e.to_string();
                assert!(matches!(e, ebpilco_api::Error::Numerical { .. }), "{text}");
            }
        }
    }
}

#[test]
fn bad_configs_and_data_are_errors() {
    assert!(
        GpConfig {
            train: false,
            ..Default::default()
        }
        .check()
        .unwrap_err()
        .to_string()
        .starts_with("train")
    );
    let bad = GpConfig {
        noise_std: Some(-1.0),
        ..Default::default()
    };
    assert!(bad.check().unwrap_err().to_string().starts_with("noise_std"));
    let d = data(6, 20, 0.01);
    let mut wrong_ls = FullStateGp::new(GpConfig {
        lengthscales: Some(vec![1.0; 3]),
        ..Default::default()
    })
    .unwrap();
    assert!(
        wrong_ls
            .fit(&spec(), &d, &mut Silent)
            .unwrap_err()
            .to_string()
            .contains("6 GP features")
    );
    let mut no_pairs = spec();
    no_pairs.position_velocity.pop();
    let err = SpeedIntegrationGp::default()
        .fit(&no_pairs, &d, &mut Silent)
        .unwrap_err()
        .to_string();
    assert!(err.contains("FullStateGp"), "{err}");
    let unfitted = SpeedIntegrationGp::default();
    assert!(unfitted.linearize(&[0.0; 4], &[0.0]).is_err());
    let mut short = d.clone();
    short.inputs.pop();
    assert!(FullStateGp::default().fit(&spec(), &short, &mut Silent).is_err());
}

#[test]
fn model_json_round_trip_keeps_the_config_and_the_fit() {
    let d = data(7, 40, 0.01);
    let mut model = SpeedIntegrationGp::new(GpConfig {
        sod: Some(Sod::default()),
        ..Default::default()
    })
    .unwrap();
    model.fit(&spec(), &d, &mut Silent).unwrap();
    let boxed: Box<dyn DynamicsModel> = Box::new(model);
    let json = serde_json::to_string(&boxed).unwrap();
    assert!(
        json.starts_with("{\"type\":\"SpeedIntegrationGp\""),
        "{}",
        &json[..60]
    );
    let back: Box<dyn DynamicsModel> = serde_json::from_str(&json).unwrap();
    assert_eq!(serde_json::to_string(&back).unwrap(), json);
    let err =
        serde_json::from_str::<Box<dyn DynamicsModel>>(r#"{"type":"SpeedIntegrationGp","trian":false}"#)
            .unwrap_err()
            .to_string();
    assert!(err.contains("unknown field `trian`"), "{err}");
}
