//! CartPoleOde against independent truth: a mass-matrix form of the equations of
//! motion integrated with a different Runge–Kutta tableau at a 250× smaller step.

use ebpilco_api::{Plant, rollout, testing::check_plant};
use ebpilco_plants::{CartPoleOde, CartPoleParams};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Lagrangian of a cart (m1) with a uniform rod (m2, length l) hinged on it, θ = 0 down:
/// `M(θ) [p̈, θ̈]ᵀ = rhs`, solved as a 2×2 system — derived independently of the
/// closed form the plant uses.
fn reference_derivative(x: &[f64; 4], u: f64) -> [f64; 4] {
    let (m1, m2, l, b, g) = (0.5, 0.5, 0.5, 0.1, 9.81);
    let (s, c) = x[2].sin_cos();
    let m11 = m1 + m2;
    let m12 = 0.5 * m2 * l * c;
    let m22 = m2 * l * l / 3.0;
    let r1 = u - b * x[1] + 0.5 * m2 * l * s * x[3] * x[3];
    let r2 = -0.5 * m2 * g * l * s;
    let det = m11 * m22 - m12 * m12;
    [
        x[1],
        (m22 * r1 - m12 * r2) / det,
        x[3],
        (m11 * r2 - m12 * r1) / det,
    ]
}

/// Kutta's 3/8-rule RK4 with `n` steps over `dt`.
fn reference_flow(x: &[f64; 4], u: f64, dt: f64, n: usize) -> [f64; 4] {
    let h = dt / n as f64;
    let add = |a: &[f64; 4], terms: &[(f64, &[f64; 4])]| -> [f64; 4] {
        std::array::from_fn(|i| a[i] + terms.iter().map(|(w, k)| w * k[i]).sum::<f64>())
    };
    let mut y = *x;
    for _ in 0..n {
        let k1 = reference_derivative(&y, u);
        let k2 = reference_derivative(&add(&y, &[(h / 3.0, &k1)]), u);
        let k3 = reference_derivative(&add(&y, &[(-h / 3.0, &k1), (h, &k2)]), u);
        let k4 = reference_derivative(&add(&y, &[(h, &k1), (-h, &k2), (h, &k3)]), u);
        y = add(
            &y,
            &[
                (h / 8.0, &k1),
                (3.0 * h / 8.0, &k2),
                (3.0 * h / 8.0, &k3),
                (h / 8.0, &k4),
            ],
        );
    }
    y
}

fn max_error_against_reference(x0: [f64; 4], inputs: &[f64]) -> f64 {
    let mut plant = CartPoleOde::default();
    let rows: Vec<Vec<f64>> = inputs.iter().map(|&u| vec![u]).collect();
    let states = rollout(&mut plant, &x0, &rows).unwrap();
    let mut truth = x0;
    let mut worst = 0.0f64;
    for (k, &u) in inputs.iter().enumerate() {
        truth = reference_flow(&truth, u, 0.05, 5000);
        for i in 0..4 {
            worst = worst.max((states[k + 1][i] - truth[i]).abs());
        }
    }
    worst
}

#[test]
fn conforms_to_the_plant_contract() {
    check_plant(Box::new(CartPoleOde::default()));
}

#[test]
fn agrees_with_an_accurate_solution_to_1e_6_over_3_s() {
    let sine: Vec<f64> = (0..60).map(|k| 10.0 * (2.0 * 0.05 * k as f64).sin()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let random: Vec<f64> = (0..60).map(|_| rng.random_range(-10.0..10.0)).collect();
    let e_sine = max_error_against_reference([0.0; 4], &sine);
    let e_rand = max_error_against_reference([0.0; 4], &random);
    let e_spin = max_error_against_reference([0.1, -1.0, 2.5, 8.0], &random);
    println!("max abs error over 3 s: sine {e_sine:.2e}, random {e_rand:.2e}, fast start {e_spin:.2e}");
    for e in [e_sine, e_rand, e_spin] {
        assert!(e < 1e-6, "integration error {e:.3e} exceeds 1e-6");
    }
}

#[test]
fn jacobians_match_central_differences() {
    let plant = CartPoleOde::default();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..10 {
        let x: [f64; 4] = std::array::from_fn(|_| rng.random_range(-3.0..3.0));
        let u = rng.random_range(-10.0..10.0);
        let (next, f_x, f_u) = plant.jacobians(&x, u);
        let value = plant.flow(&x, u);
        for i in 0..4 {
            // Dual arithmetic may round differently in the last bit.
            assert!(
                (next[i] - value[i]).abs() <= 1e-13 * (1.0 + value[i].abs()),
                "linearize's value differs from flow"
            );
        }
        let h = 1e-6;
        for j in 0..5 {
            let (mut xp, mut xm, mut up, mut um) = (x, x, u, u);
            if j < 4 {
                xp[j] += h;
                xm[j] -= h;
            } else {
                up += h;
                um -= h;
            }
            let (fp, fm) = (plant.flow(&xp, up), plant.flow(&xm, um));
            for i in 0..4 {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                let exact = if j < 4 { f_x[i][j] } else { f_u[i] };
                let rel = (fd - exact).abs() / exact.abs().max(1e-3);
                assert!(
                    rel < 1e-6,
                    "d next[{i}] / d z[{j}]: exact {exact}, fd {fd}, rel {rel:.2e}"
                );
            }
        }
    }
}

#[test]
fn saturates_the_force_at_max_force() {
    let mut a = CartPoleOde::default();
    let mut b = CartPoleOde::default();
    a.reset(&[0.0; 4]).unwrap();
    b.reset(&[0.0; 4]).unwrap();
    assert_eq!(a.step(&[-50.0]).unwrap(), b.step(&[-10.0]).unwrap());
}

#[test]
fn bad_parameters_are_errors_naming_the_key() {
    let cases = [
        (
            CartPoleParams {
                pole_mass: -0.5,
                ..Default::default()
            },
            "pole_mass",
        ),
        (
            CartPoleParams {
                dt: 0.0,
                ..Default::default()
            },
            "dt",
        ),
        (
            CartPoleParams {
                friction: f64::NAN,
                ..Default::default()
            },
            "friction",
        ),
        (
            CartPoleParams {
                substeps: 0,
                ..Default::default()
            },
            "substeps",
        ),
    ];
    for (params, key) in cases {
        let err = CartPoleOde::new(params).unwrap_err().to_string();
        assert!(err.starts_with(key), "error {err:?} does not name {key}");
    }
}

#[test]
fn defaults_are_the_mc_pilco_cart_pole() {
    let spec = CartPoleOde::default().spec();
    assert_eq!(spec.state_names, ["p", "p_dot", "theta", "theta_dot"]);
    assert_eq!(spec.input_names, ["u"]);
    assert_eq!(spec.dt, 0.05);
    assert_eq!(spec.input_bounds[0].upper, 10.0);
    assert_eq!(spec.angles, [2]);
    let from_toml: Box<dyn Plant> = toml::from_str::<std::collections::BTreeMap<String, Box<dyn Plant>>>(
        "[plant]\ntype = \"CartPoleOde\"\npole_length = 0.6\n",
    )
    .unwrap()
    .remove("plant")
    .unwrap();
    let json = serde_json::to_value(from_toml.as_ref()).unwrap();
    assert_eq!(json["pole_length"], 0.6);
    assert_eq!(json["cart_mass"], 0.5);
}

#[test]
fn as_a_model_it_passes_the_dynamics_model_kit() {
    let model = CartPoleOde::default();
    let points = vec![
        (vec![0.0, 0.0, 0.1, 0.0], vec![2.0]),
        (vec![0.3, -1.0, 2.8, 3.0], vec![-7.5]),
        (vec![-0.5, 0.5, -3.5, -6.0], vec![9.0]),
    ];
    ebpilco_api::testing::check_dynamics_model(&model, &points);
    let mut plant = CartPoleOde::default();
    plant.reset(&points[1].0).unwrap();
    let (mean, var) = ebpilco_api::model::predict_one(&model, &points[1].0, &points[1].1).unwrap();
    assert_eq!(
        mean,
        plant.step(&points[1].1).unwrap(),
        "the model is the plant's one-step map"
    );
    assert_eq!(var, vec![0.0; 4]);
}
