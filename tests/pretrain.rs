//! Policy pretraining on an iLQR controller (EB-MC-PILCO): iLQR on the true
//! cart-pole model, its controller simulated from the initial-state distribution,
//! the RBF policy fitted by least squares and by the paper's marginal-likelihood
//! objective, then compared with the controller along the nominal trajectory.

use std::path::Path;

use ebpilco::ExperimentConfig;
use ebpilco::api::observer::Silent;
use ebpilco::api::rollout::InitialVariance;
use ebpilco::api::{BayesianPretrain, Plan, Policy, PretrainMethod, Transitions};
use ebpilco::policies::{RbfPolicy, TimeVaryingLinear};
use ebpilco::prediction::{ParticleStart, Perturbations};
use ebpilco::stages::{Relabel, simulate_on_model};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const STEPS: usize = 60;

/// The true-model iLQR plan of `models/cartpole/ilqr-true-model.toml` (planned 0.5 s
/// past the trial, as the exploration stage does) and its config.
fn true_model_plan() -> (ExperimentConfig, Plan) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/cartpole/ilqr-true-model.toml");
    let mut cfg = ExperimentConfig::load(&path).unwrap();
    let spec = cfg.plant.spec();
    let model = cfg.model.as_mut().unwrap();
    model.fit(&spec, &Transitions::default(), &mut Silent).unwrap();
    let x0 = cfg.rollout.mean(&cfg.plant.rest_state());
    let plan = cfg
        .optimizer
        .as_ref()
        .unwrap()
        .optimize(
            model.as_ref(),
            cfg.cost.as_deref().unwrap(),
            &x0,
            STEPS + 10,
            None,
            &mut Silent,
        )
        .unwrap();
    (cfg, plan)
}

/// RMS and max of `π(x*_t) − u*_t` over the nominal trajectory's first `STEPS` steps.
fn nominal_error(policy: &dyn Policy, plan: &Plan) -> (f64, f64) {
    let mut u = [0.0];
    let errors: Vec<f64> = (0..STEPS)
        .map(|t| {
            policy.act(&plan.states[t], t, &mut u).unwrap();
            u[0] - plan.inputs[t][0]
        })
        .collect();
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / STEPS as f64).sqrt();
    (rms, errors.iter().fold(0.0f64, |m, e| m.max(e.abs())))
}

#[test]
fn a_pretrained_policy_reproduces_the_ilqr_inputs_on_its_trajectory() {
    let (cfg, plan) = true_model_plan();
    let spec = cfg.plant.spec();
    let controller = TimeVaryingLinear::from_plan(&plan, &spec.input_bounds, true).unwrap();
    let x0 = cfg.rollout.mean(&cfg.plant.rest_state());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let model = cfg.model.as_deref().unwrap();
    let demos = simulate_on_model(
        model,
        &controller,
        ParticleStart {
            particles: 10,
            x0_mean: &x0,
            x0_std: &[1e-4f64.sqrt(); 4],
        },
        STEPS,
        Perturbations::PARTICLES,
        &mut rng,
    )
    .unwrap();
    assert_eq!(demos.len(), 10 * STEPS);
    let (rms_controller, _) = nominal_error(&controller, &plan);
    assert!(rms_controller < 1e-12, "the controller itself: {rms_controller}");

    let mut untrained = RbfPolicy::default();
    untrained
        .initialize(&spec, &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let (rms_untrained, _) = nominal_error(&untrained, &plan);
    let mut results = Vec::new();
    for (name, method) in [
        ("mse", PretrainMethod::Mse),
        ("bayesian", PretrainMethod::Bayesian(BayesianPretrain::default())),
    ] {
        let mut policy = untrained.clone();
        let report = policy.pretrain(&demos, &method, &mut Silent).unwrap();
        let (rms, max) = nominal_error(&policy, &plan);
        println!(
            "{name}: nominal-trajectory input error rms {rms:.4} N, max {max:.4} N (untrained {rms_untrained:.2} N); \
             demonstrations rmse {:.4} N, {} iterations, {:.2} s",
            report.input_rmse, report.iterations, report.seconds
        );
        assert_eq!(report.points, 600);
        results.push((rms, report.input_rmse));
    }
    let (mse, bayesian) = (results[0], results[1]);
    // u ranges over ±10 N along the swing-up. The Bayesian fit moves the basis onto
    // the trajectories and reproduces the controller; least squares on the
    // reference's initial basis (centres within ±π, lengthscales 1) cannot follow
    // the swing-up's large velocities, but still fits better than no training.
    // Measured: rms 0.049 N on the nominal trajectory, 0.049 N on the demonstrations.
    assert!(bayesian.0 < 0.15 && bayesian.1 < 0.15, "bayesian: {bayesian:?}");
    assert!(mse.1 < rms_untrained, "mse: {mse:?}");
}

#[test]
fn pretraining_rejects_mismatched_demonstrations() {
    let (cfg, _) = true_model_plan();
    let spec = cfg.plant.spec();
    let mut policy = RbfPolicy::default();
    policy
        .initialize(&spec, &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let mut demos = ebpilco::api::Demonstrations::new(3, 1);
    demos.push(&[0.0, 0.0, 0.0], &[1.0]);
    let err = policy
        .pretrain(&demos, &PretrainMethod::Mse, &mut Silent)
        .unwrap_err()
        .to_string();
    assert!(err.contains("3 states") && err.contains("policy 4"), "{err}");
    let mut demos = ebpilco::api::Demonstrations::new(4, 1);
    demos.push(&[0.0, f64::NAN, 0.0, 0.0], &[1.0]);
    let err = policy
        .pretrain(&demos, &PretrainMethod::Mse, &mut Silent)
        .unwrap_err()
        .to_string();
    assert!(err.contains("non-finite"), "{err}");
}

/// With input noise the simulation applies perturbed inputs (the states leave the
/// noise-free path) but records the controller's own input at every visited state,
/// so the dataset shows its feedback; a negative noise std is an error.
#[test]
fn input_noise_perturbs_the_states_but_not_the_recorded_controller_inputs() {
    let (cfg, plan) = true_model_plan();
    let spec = cfg.plant.spec();
    let controller = TimeVaryingLinear::from_plan(&plan, &spec.input_bounds, true).unwrap();
    let x0 = cfg.rollout.mean(&cfg.plant.rest_state());
    let model = cfg.model.as_deref().unwrap();
    let simulate = |noise: f64| {
        let perturb = Perturbations {
            sample_model: false,
            input_noise_std: noise,
        };
        simulate_on_model(
            model,
            &controller,
            ParticleStart {
                particles: 2,
                x0_mean: &x0,
                x0_std: &[0.0; 4],
            },
            STEPS,
            perturb,
            &mut ChaCha8Rng::seed_from_u64(3),
        )
    };
    let (clean, noisy) = (simulate(0.0).unwrap(), simulate(1.0).unwrap());
    let nx = spec.state_dim();
    let mut u = [0.0];
    let mut max_state_gap = 0.0f64;
    for r in 0..noisy.len() {
        let x = &noisy.states[r * nx..(r + 1) * nx];
        controller.act(x, r / 2, &mut u).unwrap();
        assert!(
            (u[0] - noisy.inputs[r]).abs() < 1e-12,
            "row {r}: recorded {} vs the controller's {}",
            noisy.inputs[r],
            u[0]
        );
        for i in 0..nx {
            max_state_gap = max_state_gap.max((x[i] - clean.states[r * nx + i]).abs());
        }
    }
    // 1 N of noise for 3 s moves the states well away from the nominal path.
    assert!(max_state_gap > 0.05, "states moved at most {max_state_gap}");
    assert!(simulate(-1.0).is_err());
}

#[test]
fn relabelled_neighbours_carry_the_controllers_feedback_at_their_own_time() {
    let (cfg, plan) = true_model_plan();
    let spec = cfg.plant.spec();
    let controller = TimeVaryingLinear::from_plan(&plan, &spec.input_bounds, true).unwrap();
    let x0 = cfg.rollout.mean(&cfg.plant.rest_state());
    let model = cfg.model.as_deref().unwrap();
    let demos = simulate_on_model(
        model,
        &controller,
        ParticleStart {
            particles: 3,
            x0_mean: &x0,
            x0_std: &[1e-2; 4],
        },
        STEPS,
        Perturbations::PARTICLES,
        &mut ChaCha8Rng::seed_from_u64(5),
    )
    .unwrap();
    let std = [0.1, 0.5, 0.05, 0.5];
    let relabel = Relabel {
        copies: 2,
        var: InitialVariance::PerState(std.iter().map(|s| s * s).collect()),
    };
    let out = relabel
        .apply(&demos, 3, &controller, &mut ChaCha8Rng::seed_from_u64(6))
        .unwrap();
    let nx = spec.state_dim();
    assert_eq!(out.len(), 3 * demos.len());
    let (mut u, mut sum_sq) = ([0.0], [0.0; 4]);
    for i in 0..demos.len() {
        // Each visited point stays, in order, followed by its two neighbours.
        let row = 3 * i;
        assert_eq!(
            out.states[row * nx..(row + 1) * nx],
            demos.states[i * nx..(i + 1) * nx]
        );
        assert_eq!(out.inputs[row], demos.inputs[i]);
        for c in 1..=2 {
            let x = &out.states[(row + c) * nx..(row + c + 1) * nx];
            // Labelled by the controller at the visited point's time step (3 per step).
            controller.act(x, i / 3, &mut u).unwrap();
            assert!((out.inputs[row + c] - u[0]).abs() < 1e-12, "row {}", row + c);
            for j in 0..nx {
                sum_sq[j] += (x[j] - demos.states[i * nx + j]).powi(2);
            }
        }
    }
    // The displacements' std per entry within 10 % of the asked one (360 draws each:
    // the sample std's relative std is about 4 %).
    for j in 0..nx {
        let got = (sum_sq[j] / (2 * demos.len()) as f64).sqrt();
        assert!(
            (got / std[j] - 1.0).abs() < 0.1,
            "entry {j}: std {got} for {}",
            std[j]
        );
    }
    // A variance count other than the state's is an error naming the key.
    let wrong = Relabel {
        copies: 1,
        var: InitialVariance::PerState(vec![0.1; 3]),
    };
    let err = wrong
        .apply(&demos, 3, &controller, &mut ChaCha8Rng::seed_from_u64(6))
        .unwrap_err()
        .to_string();
    assert!(err.contains("PretrainPolicy.relabel.var"), "{err}");
}

#[test]
fn refining_a_converged_plan_with_a_riccati_tail_keeps_its_swing_up_and_its_final_gains() {
    // What `PretrainPolicy.refine` does with an `Ilqr` that has `tail_steps`: started
    // from a converged plan's raw inputs, the refinement keeps the swing-up (the tail
    // changes only the cost-to-go's curvature, not its gradient) while the gains near
    // the end no longer fade towards the terminal cost's one-step gain.
    let (cfg, plan) = true_model_plan();
    let model = cfg.model.as_deref().unwrap();
    let cost = cfg.cost.as_deref().unwrap();
    let x0 = cfg.rollout.mean(&cfg.plant.rest_state());
    let mut table = serde_json::to_value(cfg.optimizer.as_deref().unwrap()).unwrap();
    table["tail_steps"] = 100.into();
    let refiner: Box<dyn ebpilco::api::TrajectoryOptimizer> = serde_json::from_value(table).unwrap();
    let refined = refiner
        .optimize(
            model,
            cost,
            &x0,
            plan.steps(),
            Some(&plan.raw_inputs),
            &mut Silent,
        )
        .unwrap();
    // Same swing-up: no state moves by more than 0.05 (m, rad, or per s; 0.01 here, a
    // velocity: the Newton steps with the tail's curvature find a little more) and the
    // cost on the model is not higher than the converged plan's.
    let moved = plan
        .states
        .iter()
        .zip(&refined.states)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
        .fold(0.0f64, f64::max);
    assert!(moved < 0.05, "the refined trajectory moved by {moved}");
    assert!(
        refined.cost() <= plan.cost(),
        "{} vs {}",
        refined.cost(),
        plan.cost()
    );
    // The plain plan's last gain has faded (its pole-angle gain is under half the one
    // 20 steps earlier); the refined plan's is within 5 % of its own 20 steps earlier.
    let angle_gain = |p: &Plan, t: usize| p.gains[t][2];
    let last = plan.steps() - 1;
    let fade = |p: &Plan| angle_gain(p, last) / angle_gain(p, last - 20);
    assert!(
        fade(&plan).abs() < 0.5,
        "plain plan: last/earlier gain {}",
        fade(&plan)
    );
    assert!(
        (fade(&refined) - 1.0).abs() < 0.05,
        "refined: last/earlier gain {}",
        fade(&refined)
    );
}
