//! On a linear-quadratic problem iLQR without squashing and without the raw-input
//! cost is exact Newton: it must reproduce the finite-horizon LQR solution (inputs,
//! gains, cost), computed independently by the Riccati recursion, in one step.

mod common;

use common::{LinearModel, QuadraticCost, lqr, max_rel_diff, spec};
use ebpilco_api::observer::Recorder;
use ebpilco_api::testing::check_dynamics_model;
use ebpilco_api::{Bounds, TrajectoryOptimizer};
use ebpilco_ilqr::Ilqr;

/// An unstable 3-state system with two coupled inputs and a cost with cross terms.
fn three_states_two_inputs() -> (LinearModel, QuadraticCost) {
    let model = LinearModel {
        a: vec![1.02, 0.1, 0.0, -0.05, 0.98, 0.1, 0.02, 0.0, 1.05],
        b: vec![0.0, 0.1, 0.1, 0.0, 0.05, 0.08],
        spec: spec(3, &[Bounds::symmetric(100.0), Bounds::symmetric(100.0)]),
    };
    let cost = QuadraticCost {
        q: vec![2.0, 0.3, 0.0, 0.3, 1.0, 0.1, 0.0, 0.1, 0.5],
        r: vec![0.5, 0.1, 0.1, 0.3],
        q_final: vec![10.0, 0.0, 0.0, 0.0, 5.0, 1.0, 0.0, 1.0, 8.0],
    };
    (model, cost)
}

/// The double integrator `p' = p + dt v`, `v' = v + dt u` with dt = 0.1.
fn double_integrator(max: f64) -> (LinearModel, QuadraticCost) {
    let model = LinearModel {
        a: vec![1.0, 0.1, 0.0, 1.0],
        b: vec![0.005, 0.1],
        spec: spec(2, &[Bounds::symmetric(max)]),
    };
    let cost = QuadraticCost {
        q: vec![1.0, 0.0, 0.0, 0.1],
        r: vec![0.01],
        q_final: vec![10.0, 0.0, 0.0, 1.0],
    };
    (model, cost)
}

/// iLQR as exact Newton: the identity input map and no raw-input cost.
fn plain() -> Ilqr {
    Ilqr {
        squash: false,
        r_unsquashed: vec![0.0],
        ..Ilqr::default()
    }
}

fn check_against_lqr(model: &LinearModel, cost: &QuadraticCost, x0: &[f64], steps: usize) {
    let common::Lqr {
        gains,
        states,
        inputs,
        cost: optimal,
    } = lqr(model, cost, x0, steps);
    let mut recorder = Recorder::default();
    let plan = plain()
        .optimize(model, cost, x0, steps, None, &mut recorder)
        .unwrap();
    let e_u = max_rel_diff(&plan.inputs, &inputs);
    let e_v = max_rel_diff(&plan.raw_inputs, &inputs);
    let e_x = max_rel_diff(&plan.states, &states);
    let e_k = max_rel_diff(&plan.gains, &gains);
    let e_j = (plan.cost() - optimal).abs() / optimal;
    let zero_ff = plan
        .feedforward
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    eprintln!(
        "nx {} nu {}: inputs {e_u:.1e}, states {e_x:.1e}, gains {e_k:.1e}, cost {e_j:.1e} \
         (J {:.6} vs {optimal:.6}), |k|max {zero_ff:.1e}, history {:?}, reports {}, stop {}",
        x0.len(),
        inputs[0].len(),
        plan.cost(),
        plan.cost_history,
        recorder.progress.len(),
        plan.stop
    );
    for (what, e) in [
        ("inputs", e_u),
        ("raw inputs", e_v),
        ("states", e_x),
        ("gains", e_k),
        ("cost", e_j),
    ] {
        assert!(e < 1e-8, "{what} differ from LQR by {e:.2e}");
    }
    // One Newton step reaches the optimum; the second iteration finds nothing left.
    let improvements = plan.cost_history.len() - 1;
    assert!((1..=2).contains(&improvements), "{:?}", plan.cost_history);
    assert!(recorder.progress.len() <= 2, "{:?}", recorder.progress);
    assert_eq!(plan.stop, "converged");
    // The feedforward of a backward pass at the optimum vanishes.
    assert!(zero_ff < 1e-8, "feedforward {zero_ff:.2e} at the optimum");
    for (solver, task, _, value) in &recorder.progress {
        assert_eq!((solver.as_str(), task.as_str()), ("ilqr", "plan"));
        assert!(plan.cost_history.contains(value));
    }
    assert_eq!((plan.states.len(), plan.steps()), (steps + 1, steps));
}

#[test]
fn the_test_model_keeps_the_model_contract() {
    let (model, _) = three_states_two_inputs();
    let points = vec![
        (vec![0.3, -1.0, 2.0], vec![0.5, -0.2]),
        (vec![-1.0, 0.4, 0.1], vec![2.0, 1.0]),
    ];
    check_dynamics_model(&model, &points);
}

#[test]
fn matches_lqr_with_two_coupled_inputs() {
    let (model, cost) = three_states_two_inputs();
    check_against_lqr(&model, &cost, &[1.0, -0.5, 0.3], 40);
}

#[test]
fn matches_lqr_on_the_double_integrator() {
    let (model, cost) = double_integrator(100.0);
    check_against_lqr(&model, &cost, &[2.0, -1.0], 60);
}

#[test]
fn starting_from_given_inputs_reaches_the_same_optimum() {
    let (model, cost) = three_states_two_inputs();
    let x0 = [1.0, -0.5, 0.3];
    let common::Lqr {
        inputs,
        cost: optimal,
        ..
    } = lqr(&model, &cost, &x0, 25);
    let initial: Vec<Vec<f64>> = (0..25)
        .map(|t| vec![(t as f64).sin(), 2.0 - 0.1 * t as f64])
        .collect();
    let plan = plain()
        .optimize(
            &model,
            &cost,
            &x0,
            25,
            Some(&initial),
            &mut ebpilco_api::observer::Silent,
        )
        .unwrap();
    assert!(plan.cost_history[0] > optimal * 1.5);
    assert!(max_rel_diff(&plan.inputs, &inputs) < 1e-8);
    assert!(plan.cost_history.len() <= 3, "{:?}", plan.cost_history);
}

#[test]
fn a_riccati_tail_gives_the_infinite_horizon_gains_and_keeps_the_optimum() {
    // x' = a x + b u, cost ½ q x² + ½ r u², terminal ½ q_f x²: the discrete algebraic
    // Riccati equation has the closed form b²P² + (r − q b² − a² r) P − q r = 0.
    let (a, b, q, r) = (1.1, 0.1, 1.0, 0.1);
    let model = LinearModel {
        a: vec![a],
        b: vec![b],
        spec: spec(1, &[Bounds::symmetric(100.0)]),
    };
    let cost = QuadraticCost {
        q: vec![q],
        r: vec![r],
        q_final: vec![0.5],
    };
    let lin = r - q * b * b - a * a * r;
    let p = (-lin + (lin * lin + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
    let k_inf = -b * p * a / (r + b * b * p);
    let (x0, steps) = ([1.0], 30);
    let optimum = lqr(&model, &cost, &x0, steps);
    let silent = &mut ebpilco_api::observer::Silent;
    let short = plain().optimize(&model, &cost, &x0, steps, None, silent).unwrap();
    let tailed = Ilqr {
        tail_steps: 400,
        max_iterations: 500,
        tolerance: 1e-14,
        ..plain()
    }
    .optimize(&model, &cost, &x0, steps, None, silent)
    .unwrap();
    // Without a tail the last gain is the one-step gain of the terminal cost: far
    // from K∞; with it every gain is K∞.
    let last = |plan: &ebpilco_api::Plan| plan.gains[steps - 1][0];
    assert!(
        (last(&short) - k_inf).abs() > 0.1,
        "{} vs K∞ {k_inf}",
        last(&short)
    );
    for (t, g) in tailed.gains.iter().enumerate() {
        assert!(
            (g[0] - k_inf).abs() < 1e-9 * k_inf.abs(),
            "step {t}: {} vs K∞ {k_inf}",
            g[0]
        );
    }
    // The tail changes only the quadratic model of the cost-to-go: the plan is still
    // the finite-horizon optimum.
    assert!(max_rel_diff(&tailed.inputs, &optimum.inputs) < 1e-6);
    assert!((tailed.cost() - optimum.cost).abs() < 1e-9 * optimum.cost);
}
