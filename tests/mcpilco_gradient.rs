//! The end-to-end gradient of MC-PILCO: dJ/dθ by one reverse pass through cost,
//! sampling, GP model and RBF policy, against Richardson-extrapolated central
//! differences of J with the same noise draws (same seed), dropout included.

use ebpilco::api::observer::Silent;
use ebpilco::api::testing::{rel_error, richardson};
use ebpilco::api::{Cost, DynamicsModel, Plant, Policy};
use ebpilco::gp::SpeedIntegrationGp;
use ebpilco::mcpilco::ParticleRollout;
use ebpilco::plants::CartPoleOde;
use ebpilco::policies::RbfPolicy;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[test]
fn particle_gradient_matches_finite_differences() {
    let mut plant = CartPoleOde::default();
    let spec = Plant::spec(&plant);
    let data = ebpilco::synthetic::random_rollouts(&mut plant, 1, 60, 0.01, 0.01, 5).unwrap();
    let mut model = SpeedIntegrationGp::default();
    model.fit(&spec, &data, &mut Silent).unwrap();
    let mut policy = RbfPolicy {
        basis: 10,
        learned: None,
    };
    policy
        .initialize(&spec, &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap();
    let cost: Box<dyn Cost> = serde_json::from_str(r#"{"type":"SaturatingCost","entries":[2,0],"target":[3.141592653589793,0.0],"lengthscales":[3.0,1.0],"absolute":[true,false]}"#).unwrap();
    let (particles, steps, x0) = (5, 8, vec![0.0; 4]);
    let mut rollout = ParticleRollout::new(&model, &policy, particles, steps).unwrap();
    for dropout in [0.0, 0.25] {
        let j = |policy: &RbfPolicy, rollout: &mut ParticleRollout| {
            let mut rng = ChaCha8Rng::seed_from_u64(17);
            rollout
                .forward(&model, policy, cost.as_ref(), &x0, 1e-4, dropout, &mut rng)
                .unwrap()
                .0
        };
        let theta = policy.parameters();
        j(&policy, &mut rollout);
        let mut grad = vec![0.0; theta.len()];
        rollout
            .backward(&model, &policy, cost.as_ref(), &mut grad)
            .unwrap();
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
            "dropout {dropout}: |dJ/dθ| = {:.4}, relative error {e:.2e}",
            grad.iter().map(|g| g * g).sum::<f64>().sqrt()
        );
        assert!(
            e < 1e-5,
            "dropout {dropout}: relative error {e:.2e}\nexact {grad:?}\nfd    {fd:?}"
        );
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
    let mut policy = RbfPolicy {
        basis: 10,
        learned: None,
    };
    policy
        .initialize(&spec, &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap();
    let cost = cfg.report_cost;
    // Near upright, where the tip cost is far from saturated; the GP has data only
    // near rest, so the particles also cross from prior to posterior.
    let x0 = vec![2.9, 0.0, 0.2, 0.0];
    for steps in [8, 40] {
        let particles = 5;
        let mut rollout = ParticleRollout::new(&model, &policy, particles, steps).unwrap();
        let j = |policy: &RbfPolicy, rollout: &mut ParticleRollout| {
            let mut rng = ChaCha8Rng::seed_from_u64(17);
            rollout
                .forward(&model, policy, cost.as_ref(), &x0, 1e-4, 0.0, &mut rng)
                .unwrap()
                .0
        };
        let theta = policy.parameters();
        let j0 = j(&policy, &mut rollout);
        let mut grad = vec![0.0; theta.len()];
        rollout
            .backward(&model, &policy, cost.as_ref(), &mut grad)
            .unwrap();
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
            "{steps} steps: J = {j0:.4}, |dJ/dθ| = {:.4}, relative error {e:.2e}",
            grad.iter().map(|g| g * g).sum::<f64>().sqrt()
        );
        assert!(
            e < 1e-5,
            "{steps} steps: relative error {e:.2e}\nexact {grad:?}\nfd    {fd:?}"
        );
    }
}
