//! The end-to-end gradient of MC-PILCO: dJ/dθ by one reverse pass through cost,
//! sampling, GP model and RBF policy, against Richardson-extrapolated central
//! differences of J with the same noise draws (same seed), dropout and the policy's
//! measurement noise included.

use ebpilco::api::observer::Silent;
use ebpilco::api::testing::{rel_error, richardson};
use ebpilco::api::{Cost, DynamicsModel, Plant, Policy};
use ebpilco::gp::SpeedIntegrationGp;
use ebpilco::mcpilco::{ParticleRollout, Simulation};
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

/// The relative error of the reverse-pass dJ/dθ against finite differences, for 5
/// particles over `steps` steps from `x0` (noise seed 17); prints `label`.
#[allow(clippy::too_many_arguments)]
fn gradient_error(
    model: &SpeedIntegrationGp,
    policy: &RbfPolicy,
    cost: &dyn Cost,
    x0: &[f64],
    steps: usize,
    dropout: f64,
    measurement_std: f64,
    model_noise: bool,
    label: &str,
) -> f64 {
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
                    cost,
                    x0_mean: x0,
                    x0_var: 1e-4,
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

#[test]
fn particle_gradient_matches_finite_differences() {
    let mut plant = CartPoleOde::default();
    let spec = Plant::spec(&plant);
    let data = ebpilco::synthetic::random_rollouts(&mut plant, 1, 60, 0.01, 0.01, 5).unwrap();
    let mut model = SpeedIntegrationGp::default();
    model.fit(&spec, &data, &mut Silent).unwrap();
    let policy = policy(&spec);
    let cost: Box<dyn Cost> = serde_json::from_str(r#"{"type":"SaturatingCost","entries":[2,0],"target":[3.141592653589793,0.0],"lengthscales":[3.0,1.0],"absolute":[true,false]}"#).unwrap();
    for (dropout, noise, model_noise) in [
        (0.0, 0.0, false),
        (0.25, 0.0, false),
        (0.0, 0.05, false),
        (0.25, 0.05, false),
        (0.0, 0.0, true),
        (0.25, 0.05, true),
    ] {
        let label = format!("dropout {dropout}, measurement noise {noise}, model noise {model_noise}");
        let e = gradient_error(
            &model,
            &policy,
            cost.as_ref(),
            &[0.0; 4],
            8,
            dropout,
            noise,
            model_noise,
            &label,
        );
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
            &model,
            &policy,
            cfg.report_cost.as_ref(),
            &x0,
            steps,
            0.0,
            0.0,
            false,
            &label,
        );
        assert!(e < 1e-5, "{label}: relative error {e:.2e}");
    }
}
