//! The hot loops' versions for each vector instruction set (scalar, AVX2 + FMA,
//! AVX-512) compute the same numbers: one MC-PILCO step's particle cost and gradient —
//! the GP's batched prediction and its backward pass (SE and SE + polynomial kernels)
//! and the RBF policy's forward and backward — agree to the last bit across every level
//! this CPU supports. On a CPU without AVX-512 the test compares the levels it has
//! (and says so).

use ebpilco_api::simd::{self, SimdLevel};
use ebpilco_api::{Cost, DynamicsModel, Plant, Policy, observer::Silent};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// One step's `(cost, gradient)` on a cart-pole GP with the given polynomial degree.
fn step(degree: usize) -> (f64, Vec<f64>) {
    let mut plant = ebpilco_plants::CartPoleOde::default();
    let spec = Plant::spec(&plant);
    let data = ebpilco::synthetic::random_rollouts(&mut plant, 2, 40, 0.01, 0.01, 1).unwrap();
    let config = ebpilco_gp::GpConfig {
        polynomial_degree: degree,
        ..Default::default()
    };
    let mut model = ebpilco_gp::SpeedIntegrationGp::new(config).unwrap();
    model.fit(&spec, &data, &mut Silent).unwrap();
    let mut policy = ebpilco_policies::RbfPolicy::default();
    policy
        .initialize(&spec, &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let mut cost: Box<dyn Cost> = serde_json::from_str(
        r#"{"type":"SaturatingCost","entries":[2,0],"target":[3.141592653589793,0.0],"lengthscales":[3.0,1.0],"absolute":[true,false]}"#,
    )
    .unwrap();
    cost.bind(&spec).unwrap();
    // 37 particles: not a multiple of any vector width, so every remainder loop runs.
    let mut stepper = ebpilco_mcpilco::ParallelStep::new(&model, &policy, 37, 25, 1).unwrap();
    let sim = ebpilco_api::particles::Simulation {
        model: &model,
        policy: &policy,
        cost: Some(cost.as_ref()),
        x0_mean: &[0.0; 4],
        x0_std: &[0.01; 4],
    };
    let mut grad = vec![0.0; policy.parameters().len()];
    let (value, _) = stepper
        .value_and_gradient(&sim, 0.25, &mut ChaCha8Rng::seed_from_u64(7), &mut grad)
        .unwrap();
    (value, grad)
}

#[test]
fn every_simd_level_gives_the_same_step_to_the_last_bit() {
    let levels: Vec<SimdLevel> = SimdLevel::ALL
        .into_iter()
        .filter(|&l| l <= simd::detected())
        .collect();
    eprintln!("comparing {levels:?} (this CPU: {})", simd::detected());
    for degree in [0, 2] {
        let mut results = Vec::new();
        for &level in &levels {
            simd::set_max_level(level);
            assert_eq!(simd::active(), level);
            results.push(step(degree));
        }
        simd::set_max_level(SimdLevel::Avx512);
        let (v0, g0) = &results[0];
        assert!(v0.is_finite() && g0.iter().any(|&g| g != 0.0));
        for ((v, g), level) in results.iter().zip(&levels).skip(1) {
            assert_eq!(
                v.to_bits(),
                v0.to_bits(),
                "degree {degree}: cost at {level} differs from scalar"
            );
            let differing = g
                .iter()
                .zip(g0)
                .filter(|(a, b)| a.to_bits() != b.to_bits())
                .count();
            assert_eq!(
                differing, 0,
                "degree {degree}: {differing} gradient entries differ at {level}"
            );
        }
    }
}
