//! PlantModel: any plant as a zero-variance model. Wrapping the cart-pole ODE, its
//! Richardson-difference Jacobians match the ODE's exact (dual-number) ones to 1e-6,
//! it passes the model conformance kit, and it survives a config round trip.

use ebpilco_api::testing::check_dynamics_model;
use ebpilco_api::{DynamicsModel, Plant};
use ebpilco_plants::{CartPoleOde, PlantModel};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn points(n: usize, seed: u64) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let x = vec![
                rng.random_range(-1.0..1.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-4.0..4.0),
                rng.random_range(-6.0..6.0),
            ];
            (x, vec![rng.random_range(-8.0..8.0)])
        })
        .collect()
}

#[test]
fn jacobians_of_the_wrapped_ode_match_its_exact_ones() {
    let ode = CartPoleOde::default();
    let model = PlantModel::new(Box::new(ode.clone()));
    let mut worst = 0.0f64;
    for (x, u) in points(30, 3) {
        let lin = model.linearize(&x, &u).unwrap();
        // The ODE as a model: the same RK4 step, differentiated with dual numbers.
        let exact = DynamicsModel::linearize(&ode, &x, &u).unwrap();
        // The plant's step in f64 and the model's dual-number flow agree to round-off.
        for (a, b) in lin.mean.iter().zip(&exact.mean) {
            assert!(
                (a - b).abs() < 1e-12,
                "the mean is the plant's own step: {a} vs {b}"
            );
        }
        assert_eq!(lin.var, vec![0.0; 4]);
        for (a, b) in lin
            .f_x
            .iter()
            .chain(&lin.f_u)
            .zip(exact.f_x.iter().chain(&exact.f_u))
        {
            worst = worst.max((a - b).abs());
        }
    }
    println!("max |Richardson − exact| Jacobian entry: {worst:e}");
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn conforms_to_the_model_contract() {
    let model = PlantModel::new(Box::new(CartPoleOde::default()));
    check_dynamics_model(&model, &points(4, 5));
}

#[test]
fn round_trips_as_a_config_table() {
    let model: Box<dyn DynamicsModel> = toml::from_str::<toml::Table>(
        "type = \"PlantModel\"\n[plant]\ntype = \"CartPoleOde\"\npole_length = 0.6\n",
    )
    .map(|t| t.try_into().unwrap())
    .unwrap();
    let spec = model.spec().unwrap();
    assert_eq!(spec.state_dim(), 4);
    let json = serde_json::to_string(&model).unwrap();
    let back: Box<dyn DynamicsModel> = serde_json::from_str(&json).unwrap();
    let x = [0.1, 0.2, 2.0, -1.0];
    let a = back.linearize(&x, &[1.0]).unwrap();
    let mut ode = CartPoleOde::new(ebpilco_plants::CartPoleParams {
        pole_length: 0.6,
        ..Default::default()
    })
    .unwrap();
    ode.reset(&x).unwrap();
    assert_eq!(a.mean, ode.step(&[1.0]).unwrap());
}
