//! Both GP models against independent truth: the conformance kit (finite
//! differences), a dense closed-form posterior, and ill-posed data — with the SE
//! kernel alone and with the polynomial part "SE + P(1)" / "SE + P(2)".

use ebpilco_api::model::predict_one;
use ebpilco_api::observer::Silent;
use ebpilco_api::testing::check_dynamics_model;
use ebpilco_api::{Bounds, DynamicsModel, PositionVelocity, SystemSpec, Transitions};
use ebpilco_gp::kernel::{Polynomial, Quadratic};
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
        chain: None,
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

fn polynomial(degree: usize) -> GpConfig {
    GpConfig {
        polynomial_degree: degree,
        ..Default::default()
    }
}

#[test]
fn speed_integration_gp_with_a_polynomial_part_conforms() {
    let d = data(1, 60, 0.01);
    for degree in [1, 2] {
        let mut model = SpeedIntegrationGp::new(polynomial(degree)).unwrap();
        let report = model.fit(&spec(), &d, &mut Silent).unwrap();
        let names: Vec<&str> = report.outputs[0]
            .hyperparameters
            .iter()
            .map(|(k, _)| k.as_str())
            .collect();
        assert!(
            names.contains(&"poly_offset") && names.contains(&"poly_linear[u]"),
            "{names:?}"
        );
        assert_eq!(names.contains(&"poly_a[cos(q)]"), degree == 2, "{names:?}");
        let h = &model.ensemble().unwrap().outputs[1].posterior.hyper;
        assert_eq!(h.polynomial_degree(), degree);
        check_dynamics_model(&model, &check_points(&d));
    }
}

#[test]
fn full_state_gp_with_a_polynomial_part_conforms() {
    let d = data(2, 60, 0.01);
    for degree in [1, 2] {
        let mut model = FullStateGp::new(polynomial(degree)).unwrap();
        model.fit(&spec(), &d, &mut Silent).unwrap();
        check_dynamics_model(&model, &check_points(&d));
    }
}

/// Fixed polynomial scales of order one, so that every term of the derivatives
/// matters (a fit may shrink some scales to nothing, which would hide a wrong term).
fn fixed_polynomial(degree: usize) -> GpConfig {
    GpConfig {
        lengthscales: Some(vec![1.3, 2.0, 0.7, 0.9, 1.1, 2.5]),
        signal_std: Some(0.8),
        noise_std: Some(0.05),
        train: false,
        polynomial_degree: degree,
        polynomial_linear: Some(vec![0.3, 0.5, 0.2, 0.8, 0.6, 0.25]),
        polynomial_offset: Some(0.4),
        polynomial_a: (degree > 1).then(|| vec![0.5, 0.9, 0.4, 1.2, 0.7, 0.3]),
        polynomial_b: (degree > 1).then(|| vec![0.6, 0.2, 0.5, 0.9, 1.1, 0.35]),
        ..Default::default()
    }
}

#[test]
fn both_models_with_fixed_order_one_polynomial_scales_conform() {
    let d = data(8, 60, 0.01);
    for degree in [1, 2] {
        let mut speed = SpeedIntegrationGp::new(fixed_polynomial(degree)).unwrap();
        speed.fit(&spec(), &d, &mut Silent).unwrap();
        check_dynamics_model(&speed, &check_points(&d));
        let mut full = FullStateGp::new(fixed_polynomial(degree)).unwrap();
        full.fit(&spec(), &d, &mut Silent).unwrap();
        check_dynamics_model(&full, &check_points(&d));
    }
}

#[test]
fn sod_model_with_a_polynomial_part_conforms_and_keeps_fewer_points() {
    let d = data(3, 120, 0.01);
    let config = GpConfig {
        sod: Some(Sod::default()),
        ..polynomial(2)
    };
    let mut model = SpeedIntegrationGp::new(config).unwrap();
    let report = model.fit(&spec(), &d, &mut Silent).unwrap();
    for o in &report.outputs {
        assert!(o.points_kept < o.points && o.points_kept > 5, "{o:?}");
    }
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
        let se = h.signal_std.powi(2) * (-e).exp();
        // φ(z) = [c_d z_d, c_0]: k1 = φ(a)·φ(b); k2 = (Σ (a_d z_d)(a_d z'_d))(Σ (b_d z_d)(b_d z'_d)).
        let poly = h.polynomial.as_ref().map_or(0.0, |p| {
            let dot = |s: &[f64]| -> f64 { (0..a.len()).map(|d| (s[d] * a[d]) * (s[d] * b[d])).sum() };
            let k1 = dot(&p.linear) + p.offset.powi(2);
            k1 + p.quadratic.as_ref().map_or(0.0, |q| dot(&q.a) * dot(&q.b))
        });
        se + poly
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
    fixed_hyperparameters_match_the_dense_closed_form(None);
}

#[test]
fn fixed_hyperparameters_with_a_polynomial_part_match_the_dense_closed_form_to_1e_9() {
    let linear = vec![0.3, 0.5, 0.2, 0.8, 0.6, 0.25];
    fixed_hyperparameters_match_the_dense_closed_form(Some(Polynomial {
        linear: linear.clone(),
        offset: 0.4,
        quadratic: None,
    }));
    fixed_hyperparameters_match_the_dense_closed_form(Some(Polynomial {
        linear,
        offset: 0.4,
        quadratic: Some(Quadratic {
            a: vec![0.5, 0.9, 0.4, 1.2, 0.7, 0.3],
            b: vec![0.6, 0.2, 0.5, 0.9, 1.1, 0.35],
        }),
    }));
}

fn fixed_hyperparameters_match_the_dense_closed_form(polynomial: Option<Polynomial>) {
    let d = data(4, 60, 0.01);
    let ls = vec![1.3, 2.0, 0.7, 0.9, 1.1, 2.5];
    let config = GpConfig {
        lengthscales: Some(ls.clone()),
        signal_std: Some(0.8),
        noise_std: Some(0.05),
        train: false,
        polynomial_degree: polynomial.as_ref().map_or(0, Polynomial::degree),
        polynomial_linear: polynomial.as_ref().map(|p| p.linear.clone()),
        polynomial_offset: polynomial.as_ref().map(|p| p.offset),
        polynomial_a: polynomial
            .as_ref()
            .and_then(|p| p.quadratic.as_ref())
            .map(|q| q.a.clone()),
        polynomial_b: polynomial
            .as_ref()
            .and_then(|p| p.quadratic.as_ref())
            .map(|q| q.b.clone()),
        ..Default::default()
    };
    let mut model = FullStateGp::new(config).unwrap();
    let report = model.fit(&spec(), &d, &mut Silent).unwrap();
    assert_eq!(report.outputs[0].iterations, 0);
    let h = SeArd {
        lengthscales: ls,
        signal_std: 0.8,
        noise_std: 0.05,
        polynomial: polynomial.clone(),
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
    println!(
        "max deviation from the dense posterior (polynomial degree {}): {worst:.2e}",
        h.polynomial_degree()
    );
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

#[test]
fn bad_polynomial_configs_are_errors_naming_the_key() {
    let err = polynomial(3).check().unwrap_err().to_string();
    assert!(
        err.starts_with("polynomial_degree") && err.contains("0 (SE kernel only), 1 or 2, got 3"),
        "{err}"
    );
    let err = serde_json::from_str::<Box<dyn DynamicsModel>>(
        r#"{"type":"SpeedIntegrationGp","polynomial_degree":3}"#,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("polynomial_degree"), "{err}");
    let err = GpConfig {
        polynomial_a: Some(vec![1.0; 6]),
        ..polynomial(1)
    }
    .check()
    .unwrap_err()
    .to_string();
    assert!(err.starts_with("polynomial_a") && err.contains(">= 2"), "{err}");
    let err = GpConfig {
        polynomial_offset: Some(-1.0),
        ..polynomial(2)
    }
    .check()
    .unwrap_err()
    .to_string();
    assert!(
        err.starts_with("polynomial_offset") && err.contains("positive"),
        "{err}"
    );
    let fixed_se = GpConfig {
        lengthscales: Some(vec![1.0; 6]),
        signal_std: Some(1.0),
        noise_std: Some(0.1),
        train: false,
        ..polynomial(2)
    };
    let err = fixed_se.check().unwrap_err().to_string();
    assert!(
        err.starts_with("train") && err.contains("polynomial_linear"),
        "{err}"
    );
    let mut wrong = FullStateGp::new(GpConfig {
        polynomial_b: Some(vec![1.0; 4]),
        ..polynomial(2)
    })
    .unwrap();
    let err = wrong
        .fit(&spec(), &data(6, 20, 0.01), &mut Silent)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("polynomial_b") && err.contains("6 GP features"),
        "{err}"
    );
}

/// Experiment runs resume only if their re-serialised config is byte-identical, so a
/// config without the polynomial part must serialise exactly as before it existed
/// (this string was written by the code before), and `polynomial_degree` appears only
/// when set.
#[test]
fn configs_without_a_polynomial_part_serialise_as_before() {
    let before = r#"{"train":true,"train_signal":false,"min_noise_std":0.0001,"warm_start":false,"optimizer":{"method":"lbfgs","max_iterations":200,"value_tolerance":1e-9}}"#;
    assert_eq!(serde_json::to_string(&GpConfig::default()).unwrap(), before);
    let back: GpConfig = serde_json::from_str(before).unwrap();
    assert_eq!(back, GpConfig::default());
    let with = serde_json::to_string(&polynomial(2)).unwrap();
    assert!(with.ends_with(r#""polynomial_degree":2}"#), "{with}");
    assert_eq!(serde_json::from_str::<GpConfig>(&with).unwrap(), polynomial(2));
}

/// A fitted `model.json` written by the code before the polynomial part existed (SoD
/// on, three transitions) still loads, predicts bit for bit what that code predicted,
/// and re-serialises to the same JSON.
#[test]
fn a_model_json_from_before_the_polynomial_part_still_loads() {
    let json = r#"{"type":"SpeedIntegrationGp","fitted":{"outputs":[{"hyperparameters":{"lengthscales":[0.3856156245078208,2.1265322047243105,2052075732999.363,41526421.845353514,339.0130466286273,28.174580469592883],"noise_std":0.00010000241681779112,"signal_std":1.0},"inputs":[[0.0,0.1,-0.2,0.29552020666133955,0.955336489125606,1.0],[0.01,0.2,-0.4,0.28595222510483553,0.9582438755126972,-0.5],[0.02,0.15,-0.1,0.26673143668883115,0.9637708963658905,-2.0]],"name":"delta p_dot","targets":[0.1,-0.05000000000000002,-0.09999999999999999]},{"hyperparameters":{"lengthscales":[0.8195394764757403,0.53678877462071,3.3281441756587116e+30,264862866782516.16,238.8502327332941,8.58718821048335],"noise_std":0.0001,"signal_std":1.0},"inputs":[[0.0,0.1,-0.2,0.29552020666133955,0.955336489125606,1.0],[0.01,0.2,-0.4,0.28595222510483553,0.9582438755126972,-0.5],[0.02,0.15,-0.1,0.26673143668883115,0.9637708963658905,-2.0]],"name":"delta q_dot","targets":[-0.2,0.30000000000000004,0.4]}],"spec":{"angles":[2],"dt":0.05,"input_bounds":[{"lower":-3.0,"upper":3.0}],"input_names":["u"],"position_velocity":[{"position":0,"velocity":1},{"position":2,"velocity":3}],"state_names":["p","p_dot","q","q_dot"]}},"min_noise_std":0.0001,"optimizer":{"max_iterations":200,"method":"lbfgs","value_tolerance":1e-9},"sod":{"mode":"relative","threshold":0.5},"train":true,"train_signal":false,"warm_start":false}"#;
    let model: Box<dyn DynamicsModel> = serde_json::from_str(json).unwrap();
    let (mean, var) = predict_one(model.as_ref(), &[0.0, 0.1, 0.2, 0.0], &[0.5]).unwrap();
    assert_eq!(
        mean,
        [
            0.006935690804526986,
            0.1774276321810794,
            0.1970188741694681,
            -0.11924503322127644
        ]
    );
    assert_eq!(
        var,
        [
            8.034937713343254e-8,
            0.00012855900341349202,
            5.296805382214686e-7,
            0.0008474888611543496
        ]
    );
    let again = serde_json::to_string(&model).unwrap();
    assert_eq!(again, json);
}

#[test]
fn model_json_round_trip_keeps_the_polynomial_part() {
    let d = data(7, 40, 0.01);
    let mut model = SpeedIntegrationGp::new(polynomial(2)).unwrap();
    model.fit(&spec(), &d, &mut Silent).unwrap();
    let boxed: Box<dyn DynamicsModel> = Box::new(model);
    let json = serde_json::to_string(&boxed).unwrap();
    assert!(json.contains(r#""polynomial":{"linear":["#) && json.contains(r#""quadratic":{"a":["#));
    let back: Box<dyn DynamicsModel> = serde_json::from_str(&json).unwrap();
    assert_eq!(serde_json::to_string(&back).unwrap(), json);
    let (x, u) = (&d.states[5], &d.inputs[5]);
    assert_eq!(
        predict_one(back.as_ref(), x, u).unwrap(),
        predict_one(boxed.as_ref(), x, u).unwrap()
    );
    // A stored polynomial part of the wrong size is an error, not a panic.
    let bad = json.replacen(r#""linear":["#, r#""linear":[1.0,"#, 1);
    let err = serde_json::from_str::<Box<dyn DynamicsModel>>(&bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("polynomial kernel part needs 6 scales"), "{err}");
}

/// The kit batches only three rows; this checks a batch of 21 (more than one SIMD
/// block of the hot loops, plus a remainder) row by row against single-row
/// predictions and backward passes, which the kit checks against finite differences.
#[test]
fn polynomial_batches_of_full_blocks_equal_single_rows() {
    let d = data(9, 60, 0.01);
    let (nx, nu, m) = (4, 1, 21);
    for degree in [1, 2] {
        let mut model = SpeedIntegrationGp::new(fixed_polynomial(degree)).unwrap();
        model.fit(&spec(), &d, &mut Silent).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(degree as u64);
        let x: Vec<f64> = (0..m)
            .flat_map(|i| d.states[2 * i].clone())
            .map(|v| v + rng.random_range(-0.1..0.1))
            .collect();
        let u: Vec<f64> = (0..m).map(|i| d.inputs[2 * i + 1][0]).collect();
        let (gm, gv): (Vec<f64>, Vec<f64>) = (0..m * nx)
            .map(|_| (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)))
            .unzip();
        let mut tape = model.new_tape(m).unwrap();
        let (mut mean, mut var) = (vec![0.0; m * nx], vec![0.0; m * nx]);
        model.predict(&x, &u, &mut tape, &mut mean, &mut var).unwrap();
        let (mut dx, mut du) = (vec![0.0; m * nx], vec![0.0; m * nu]);
        model.backward(&mut tape, &gm, &gv, &mut dx, &mut du).unwrap();
        let mut worst = 0.0f64;
        for p in 0..m {
            let (rows, urow) = (p * nx..(p + 1) * nx, p..p + 1);
            let mut t1 = model.new_tape(1).unwrap();
            let (mut m1, mut v1) = (vec![0.0; nx], vec![0.0; nx]);
            model
                .predict(&x[rows.clone()], &u[urow.clone()], &mut t1, &mut m1, &mut v1)
                .unwrap();
            let (mut dx1, mut du1) = (vec![0.0; nx], vec![0.0; nu]);
            model
                .backward(&mut t1, &gm[rows.clone()], &gv[rows.clone()], &mut dx1, &mut du1)
                .unwrap();
            let pairs = mean[rows.clone()]
                .iter()
                .zip(&m1)
                .chain(var[rows.clone()].iter().zip(&v1))
                .chain(dx[rows].iter().zip(&dx1))
                .chain(du[urow].iter().zip(&du1));
            for (a, b) in pairs {
                worst = worst.max((a - b).abs() / b.abs().max(1e-3));
            }
        }
        println!("degree {degree}: batch of {m} vs single rows, max relative deviation {worst:.2e}");
        assert!(worst < 1e-9, "degree {degree}: deviation {worst:.3e}");
    }
}

/// Transitions whose velocity changes are on a scale of 10 (a light, fast link):
/// `Δq̇ = 10 sin(q + q̇) cos 2p + 3u`, `Δṗ = u`, states drawn at random.
fn large_scale_data() -> Transitions {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut t = Transitions::default();
    for _ in 0..150 {
        let x: Vec<f64> = vec![
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-5.0..5.0),
        ];
        let u = rng.random_range(-3.0..3.0);
        let (dp, dq) = (u, 10.0 * (x[2] + x[3]).sin() * (2.0 * x[0]).cos() + 3.0 * u);
        let next = vec![
            x[0] + 0.05 * x[1] + 0.025 * dp,
            x[1] + dp,
            x[2] + 0.05 * x[3] + 0.025 * dq,
            x[3] + dq,
        ];
        t.states.push(x);
        t.inputs.push(vec![u]);
        t.next_states.push(next);
    }
    t
}

#[test]
fn a_fixed_signal_std_far_below_the_targets_scale_is_warned_about() {
    let data = large_scale_data();
    let mut fixed = SpeedIntegrationGp::default();
    let mut seen = ebpilco_api::observer::Recorder::default();
    let report = fixed.fit(&spec(), &data, &mut seen).unwrap();
    assert_eq!(seen.warnings.len(), 1, "{:?}", seen.warnings);
    let w = &seen.warnings[0];
    assert!(
        w.contains("delta q_dot") && w.contains("train_signal = true"),
        "{w}"
    );
    let noise = |r: &ebpilco_api::model::FitReport| {
        r.outputs[1]
            .hyperparameters
            .iter()
            .find(|(k, _)| k == "noise_std")
            .unwrap()
            .1
    };
    // The fit explains the targets (std ≈ 8) mostly as noise.
    assert!(noise(&report) > 1.0, "noise_std {}", noise(&report));

    let mut trained = SpeedIntegrationGp::new(GpConfig {
        train_signal: true,
        ..GpConfig::default()
    })
    .unwrap();
    let mut quiet = ebpilco_api::observer::Recorder::default();
    let report = trained.fit(&spec(), &data, &mut quiet).unwrap();
    assert!(quiet.warnings.is_empty(), "{:?}", quiet.warnings);
    // Noise-free targets: with λ trained the noise falls to its floor's order.
    assert!(noise(&report) < 0.1, "noise_std {}", noise(&report));
}

#[test]
fn a_fitted_signal_std_starts_at_the_targets_scale_and_a_fixed_one_at_the_reference_value() {
    let y = [10.0, -10.0, 30.0, -30.0];
    let std = (500.0f64).sqrt();
    let fitted = GpConfig {
        train_signal: true,
        ..GpConfig::default()
    };
    assert!((fitted.initial(2, &y).unwrap().signal_std - std).abs() < 1e-12);
    assert_eq!(GpConfig::default().initial(2, &y).unwrap().signal_std, 1.0);
    let given = GpConfig {
        signal_std: Some(3.0),
        ..fitted
    };
    assert_eq!(given.initial(2, &y).unwrap().signal_std, 3.0);
}

/// An edited model file is refused with the key that is wrong, never a panic or a
/// model that predicts NaN: outputs missing, extra or out of order, and hyperparameters
/// or training data no fit could have produced.
#[test]
fn edited_model_files_are_refused_naming_the_key() {
    let d = data(7, 30, 0.01);
    let mut model = SpeedIntegrationGp::new(GpConfig::default()).unwrap();
    model.fit(&spec(), &d, &mut Silent).unwrap();
    let boxed: Box<dyn DynamicsModel> = Box::new(model);
    let good: serde_json::Value = serde_json::to_value(&boxed).unwrap();
    let load = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut v = good.clone();
        edit(&mut v);
        serde_json::from_value::<Box<dyn DynamicsModel>>(v)
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    load(&|_| ()).unwrap();
    fn outputs(v: &serde_json::Value) -> Vec<serde_json::Value> {
        v["fitted"]["outputs"].as_array().unwrap().clone()
    }
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(Edit, &str)> = vec![
        (
            Box::new(|v| v["fitted"]["outputs"] = serde_json::json!([])),
            "needs 2 fitted GP(s) on its spec (delta p_dot, delta q_dot), the file has 0",
        ),
        (
            Box::new(|v| {
                let first = outputs(v)[0].clone();
                v["fitted"]["outputs"].as_array_mut().unwrap().push(first);
            }),
            "the file has 3",
        ),
        (
            Box::new(|v| {
                let mut o = outputs(v);
                o.reverse();
                v["fitted"]["outputs"] = serde_json::Value::Array(o);
            }),
            "the file has 2 (delta q_dot, delta p_dot)",
        ),
        (
            Box::new(|v| v["fitted"]["outputs"][1]["hyperparameters"]["lengthscales"][2] = (-1.0).into()),
            "fitted GP delta q_dot: lengthscales[3]: must be a positive finite number, got -1",
        ),
        (
            Box::new(|v| v["fitted"]["outputs"][0]["hyperparameters"]["noise_std"] = (-0.1).into()),
            "fitted GP delta p_dot: noise_std: must be a finite number ≥ 0, got -0.1",
        ),
        (
            Box::new(|v| v["fitted"]["outputs"][0]["hyperparameters"]["signal_std"] = 0.0.into()),
            "signal_std: must be a positive finite number",
        ),
        (
            Box::new(|v| {
                v["fitted"]["outputs"][0]["inputs"] = serde_json::json!([]);
                v["fitted"]["outputs"][0]["targets"] = serde_json::json!([]);
            }),
            "inputs: a fitted GP needs at least one training input",
        ),
    ];
    for (i, (edit, expected)) in cases.iter().enumerate() {
        let err = load(edit.as_ref()).expect_err(&format!("case {i} was accepted"));
        assert!(err.contains(expected), "case {i}: {err}");
    }
}

#[test]
fn a_fit_whose_likelihood_is_not_finite_is_an_error_not_a_model() {
    // Velocity changes of 1e160: y'Γ⁻¹y overflows at every hyperparameter L-BFGS
    // tries, so there is no fitted model to return.
    let mut d = data(3, 40, 0.01);
    for (k, next) in d.next_states.iter_mut().enumerate() {
        next[1] += if k % 2 == 0 { 1e160 } else { -1e160 };
    }
    let mut model = SpeedIntegrationGp::new(GpConfig::default()).unwrap();
    let err = model.fit(&spec(), &d, &mut Silent).unwrap_err().to_string();
    assert!(
        err.contains("GP delta p_dot") && err.contains("log marginal likelihood is"),
        "{err}"
    );
    assert!(model.spec().is_none(), "no fitted model is kept");
}

#[test]
fn settings_are_checked_against_the_spec_before_any_data() {
    // 3 non-angle states + (cos, sin) of the angle + 1 input = 6 GP features.
    let spec = spec();
    let ok = GpConfig {
        lengthscales: Some(vec![1.0; 6]),
        ..GpConfig::default()
    };
    assert!(SpeedIntegrationGp::new(ok.clone()).unwrap().check(&spec).is_ok());
    let wrong = GpConfig {
        lengthscales: Some(vec![1.0; 2]),
        ..GpConfig::default()
    };
    let err = FullStateGp::new(wrong)
        .unwrap()
        .check(&spec)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("lengthscales") && err.contains("6 GP features, 2"),
        "{err}"
    );
}

#[test]
fn noise_variance_is_the_fitted_noise_as_predict_scales_it() {
    let d = data(4, 40, 0.01);
    let mut model = SpeedIntegrationGp::new(GpConfig::default()).unwrap();
    assert!(model.noise_variance().is_err(), "not fitted yet");
    model.fit(&spec(), &d, &mut Silent).unwrap();
    let n = model.noise_variance().unwrap();
    let ens = model.ensemble().unwrap();
    let (s_p, s_q) = (
        ens.outputs[0].posterior.hyper.noise_std.powi(2),
        ens.outputs[1].posterior.hyper.noise_std.powi(2),
    );
    // Velocities carry σ_n², positions (T_s/2)² σ_n², as predict's latent variance.
    let dt2 = 0.25 * 0.05 * 0.05;
    let expected = [dt2 * s_p, s_p, dt2 * s_q, s_q];
    for (a, b) in n.iter().zip(expected) {
        assert!((a - b).abs() <= 1e-15 * b.abs(), "{n:?} vs {expected:?}");
    }
}
