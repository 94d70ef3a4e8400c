//! The end-to-end gradient of MC-PILCO: dJ/dθ by one reverse pass through cost,
//! sampling, GP model and RBF policy, against Richardson-extrapolated central
//! differences of J with the same noise draws (same seed), dropout and the policy's
//! measurement noise included.

use ebpilco::api::observer::Silent;
use ebpilco::api::particles::{ParticleRollout, Simulation};
use ebpilco::api::testing::{rel_error, richardson};
use ebpilco::api::{Cost, DynamicsModel, Plant, Policy};
use ebpilco::gp::SpeedIntegrationGp;
use ebpilco::plants::CartPoleOde;
use ebpilco::policies::RbfPolicy;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A 10-basis RBF policy initialised from seed 3.
fn policy(spec: &ebpilco::api::SystemSpec) -> RbfPolicy {
    let mut policy = RbfPolicy {
        basis: 10,
        learned: None,
    };
    policy
        .initialize(spec, &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap();
    policy
}

/// The randomness of one gradient check's rollout.
#[derive(Debug, Clone, Copy)]
struct Noise {
    dropout: f64,
    measurement_std: f64,
    model_noise: bool,
}

/// No dropout, measurement noise or model noise.
const NO_NOISE: Noise = Noise {
    dropout: 0.0,
    measurement_std: 0.0,
    model_noise: false,
};

/// The relative error of the reverse-pass dJ/dθ against finite differences, for 5
/// particles over `steps` steps from `x0` (noise seed 17); prints `label`.
fn gradient_error(
    (model, policy, cost): (&SpeedIntegrationGp, &RbfPolicy, &dyn Cost),
    x0: &[f64],
    steps: usize,
    noise: Noise,
    label: &str,
) -> f64 {
    let Noise {
        dropout,
        measurement_std,
        model_noise,
    } = noise;
    let mut rollout = ParticleRollout::new(model, policy, 5, steps).unwrap();
    rollout.set_measurement_std(measurement_std);
    rollout.set_model_noise(model, model_noise).unwrap();
    let j = |policy: &RbfPolicy, rollout: &mut ParticleRollout| {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        rollout
            .forward(
                &Simulation {
                    model,
                    policy,
                    cost: Some(cost),
                    x0_mean: x0,
                    x0_std: &[1e-4f64.sqrt(); 4],
                },
                dropout,
                &mut rng,
            )
            .unwrap()
            .0
    };
    let theta = policy.parameters();
    let j0 = j(policy, &mut rollout);
    let mut grad = vec![0.0; theta.len()];
    rollout.backward(model, policy, cost, &mut grad).unwrap();
    let mut probe = policy.clone();
    let fd: Vec<f64> = (0..theta.len())
        .map(|k| {
            richardson(
                |dz| {
                    let mut th = theta.clone();
                    th[k] += dz;
                    probe.set_parameters(&th).unwrap();
                    vec![j(&probe, &mut rollout)]
                },
                theta[k],
            )[0]
        })
        .collect();
    let e = rel_error(&grad, &fd, 1e-8);
    println!(
        "{label}: J = {j0:.4}, |dJ/dθ| = {:.4}, relative error {e:.2e}",
        grad.iter().map(|g| g * g).sum::<f64>().sqrt()
    );
    if e >= 1e-5 {
        println!("exact {grad:?}\nfd    {fd:?}");
    }
    e
}

/// A GP fitted on one random cart-pole rollout, the 10-basis policy and MC-PILCO's
/// saturating cost on the cart-pole.
fn cartpole() -> (SpeedIntegrationGp, RbfPolicy, Box<dyn Cost>) {
    let mut plant = CartPoleOde::default();
    let spec = Plant::spec(&plant);
    let data = ebpilco::synthetic::random_rollouts(&mut plant, 1, 60, 0.01, 0.01, 5).unwrap();
    let mut model = SpeedIntegrationGp::default();
    model.fit(&spec, &data, &mut Silent).unwrap();
    let policy = policy(&spec);
    let cost: Box<dyn Cost> = serde_json::from_str(r#"{"type":"SaturatingCost","entries":[2,0],"target":[3.141592653589793,0.0],"lengthscales":[3.0,1.0],"absolute":[true,false]}"#).unwrap();
    (model, policy, cost)
}

#[test]
fn particle_gradient_matches_finite_differences() {
    let (model, policy, cost) = cartpole();
    for (dropout, noise, model_noise) in [
        (0.0, 0.0, false),
        (0.25, 0.0, false),
        (0.0, 0.05, false),
        (0.25, 0.05, false),
        (0.0, 0.0, true),
        (0.25, 0.05, true),
    ] {
        let label = format!("dropout {dropout}, measurement noise {noise}, model noise {model_noise}");
        let noise = Noise {
            dropout,
            measurement_std: noise,
            model_noise,
        };
        let e = gradient_error((&model, &policy, cost.as_ref()), &[0.0; 4], 8, noise, &label);
        assert!(e < 1e-5, "{label}: relative error {e:.2e}");
    }
}

/// The same check on the pendubot from its config: a GP on two integrated angles, the
/// URDF chain's `TipCost` and the six-input RBF policy, over a long enough rollout
/// for the links to fall from near upright.
#[test]
fn pendubot_particle_gradient_matches_finite_differences() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/pendubot/base.toml");
    let cfg = ebpilco::experiment::ExperimentConfig::load(&path).unwrap();
    let mut plant = cfg.plant;
    let spec = plant.spec();
    let data = ebpilco::synthetic::random_rollouts(plant.as_mut(), 2, 60, 0.01, 0.01, 5).unwrap();
    let mut model = SpeedIntegrationGp::default();
    model.fit(&spec, &data, &mut Silent).unwrap();
    let policy = policy(&spec);
    // Near upright, where the tip cost is far from saturated; the GP has data only
    // near rest, so the particles also cross from prior to posterior.
    let x0 = [2.9, 0.0, 0.2, 0.0];
    for steps in [8, 40] {
        let label = format!("{steps} steps");
        let e = gradient_error(
            (&model, &policy, cfg.report_cost.as_ref()),
            &x0,
            steps,
            NO_NOISE,
            &label,
        );
        assert!(e < 1e-5, "{label}: relative error {e:.2e}");
    }
}

/// The forward-only rollout (the one `compare` and pretraining use: the policy acts
/// per particle through `act`) simulates the same particles as the optimiser's
/// (batched `act_batch`, tapes kept) from the same draws; without model sampling and
/// initial spread every particle follows the model's mean; and what a forward-only
/// rollout cannot do (dropout, a reverse pass) is an error.
#[test]
fn forward_only_particles_match_the_optimisers() {
    let (model, policy, cost) = cartpole();
    let cost = cost.as_ref();
    let (spread, none) = ([1e-4f64.sqrt(); 4], [0.0; 4]);
    let sim = |cost, x0_std| Simulation {
        model: &model,
        policy: &policy,
        cost,
        x0_mean: &[0.0; 4],
        x0_std,
    };
    let (m, steps) = (7, 30);
    let mut batched = ParticleRollout::new(&model, &policy, m, steps).unwrap();
    let mut single = ParticleRollout::forward_only(&model, m, steps).unwrap();
    let (j_batched, _) = batched
        .forward(&sim(Some(cost), &spread), 0.0, &mut ChaCha8Rng::seed_from_u64(9))
        .unwrap();
    let (j_single, _) = single
        .forward(&sim(Some(cost), &spread), 0.0, &mut ChaCha8Rng::seed_from_u64(9))
        .unwrap();
    assert!(
        (j_batched - j_single).abs() < 1e-10 * j_batched.abs(),
        "{j_batched} vs {j_single}"
    );
    let gap = (0..steps)
        .flat_map(|t| {
            batched.states[t]
                .iter()
                .zip(&single.states[t])
                .map(|(a, b)| (a - b).abs())
        })
        .fold(0.0f64, f64::max);
    assert!(gap < 1e-9, "largest state difference {gap:.2e}");
    assert!(j_single > 0.0 && single.states[steps - 1].iter().any(|v| v.abs() > 1e-3));

    single.set_model_sampling(false);
    let (j_none, spread) = single
        .forward(&sim(None, &none), 0.0, &mut ChaCha8Rng::seed_from_u64(9))
        .unwrap();
    assert_eq!((j_none, spread), (0.0, 0.0), "no cost: no estimate");
    for t in 0..steps {
        let first = &single.states[t][..4];
        for p in 1..m {
            assert_eq!(
                &single.states[t][p * 4..(p + 1) * 4],
                first,
                "step {t}, particle {p}"
            );
        }
    }
    assert!(
        single
            .forward(&sim(None, &none), 0.25, &mut ChaCha8Rng::seed_from_u64(9))
            .is_err()
    );
    let mut grad = vec![0.0; policy.parameters().len()];
    assert!(single.backward(&model, &policy, cost, &mut grad).is_err());
    assert!(
        batched.set_input_noise(0.1).is_err(),
        "input noise is forward-only"
    );
    assert!(single.set_input_noise(f64::NAN).is_err());
}
