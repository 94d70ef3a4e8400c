//! [`check_trajectory_optimizer`].

use crate::cost::Cost;
use crate::model::{DynamicsModel, predict_one};
use crate::observer::Silent;
use crate::trajectory::{Plan, TrajectoryOptimizer};

/// Relative closeness for values that must agree up to round-off.
fn close(a: f64, b: f64, tolerance: f64) -> bool {
    (a - b).abs() <= tolerance * (1.0 + a.abs().max(b.abs()))
}

/// Checks the [`TrajectoryOptimizer`] contract on a fitted `model` (whose spec the
/// optimiser and `cost` are checked against) for `steps` steps from `x0`:
/// - `check` accepts the model's spec;
/// - the plan's shapes: `steps + 1` states starting at `x0`, `steps` applied and raw
///   inputs and feedforward terms (`nu` each), `nu × nx` gains, a finite cost history
///   with its initial entry;
/// - the states are the model's mean rollout of the applied inputs, and each applied
///   input is `squash` of its raw one, inside the input bounds when the optimiser
///   squashes (all to 1e-9, relative);
/// - `unsquash` inverts `squash` inside the bounds;
/// - the plan's cost (the history's last entry) is at least its trajectory's
///   running plus terminal cost (an optimiser may add terms of its own, such as
///   iLQR's weight on the raw input), and no higher than the initial entry (a
///   descent method);
/// - warm-started from its own raw inputs it ends no higher than the plan's cost;
/// - it is deterministic, and a JSON round trip (its plugin registration) gives an
///   optimiser that returns the same plan.
///
/// Returns the plan, for the caller's own assertions.
pub fn check_trajectory_optimizer(
    optimizer: &dyn TrajectoryOptimizer,
    model: &dyn DynamicsModel,
    cost: &dyn Cost,
    x0: &[f64],
    steps: usize,
) -> Plan {
    let spec = model
        .spec()
        .expect("check_trajectory_optimizer needs a fitted model (with a spec)");
    optimizer
        .check(spec)
        .unwrap_or_else(|e| panic!("{optimizer:?} rejects the model's spec: {e}"));
    let (nx, nu) = (spec.state_dim(), spec.input_dim());
    let run = |opt: &dyn TrajectoryOptimizer, initial: Option<&[Vec<f64>]>| {
        opt.optimize(model, cost, x0, steps, initial, &mut Silent)
            .unwrap_or_else(|e| panic!("{opt:?} failed to plan: {e}"))
    };
    let plan = run(optimizer, None);

    assert_eq!(plan.states.len(), steps + 1, "states: steps + 1 rows");
    assert_eq!(plan.states[0], x0, "the plan starts at x0");
    for (name, rows, width) in [
        ("inputs", &plan.inputs, nu),
        ("raw_inputs", &plan.raw_inputs, nu),
        ("feedforward", &plan.feedforward, nu),
        ("gains", &plan.gains, nu * nx),
    ] {
        assert_eq!(rows.len(), steps, "{name}: one row per step");
        assert!(rows.iter().all(|r| r.len() == width), "{name}: rows of {width}");
    }
    assert!(plan.states.iter().all(|x| x.len() == nx), "states: rows of {nx}");
    assert!(
        !plan.cost_history.is_empty() && plan.cost_history.iter().all(|c| c.is_finite()),
        "cost history: finite, with the initial entry ({:?})",
        plan.cost_history
    );

    let mut total = 0.0;
    for t in 0..steps {
        let (x, u, v) = (&plan.states[t], &plan.inputs[t], &plan.raw_inputs[t]);
        for (j, b) in spec.input_bounds.iter().enumerate() {
            let s = optimizer.squash(v[j], b.lower, b.upper);
            assert!(
                close(u[j], s, 1e-9),
                "step {t} input {j}: applied {} ≠ squash(raw) {s}",
                u[j]
            );
            if optimizer.squashes() {
                assert!(
                    u[j] >= b.lower && u[j] <= b.upper,
                    "step {t} input {j}: {} outside the bounds",
                    u[j]
                );
            }
        }
        let (mean, _) = predict_one(model, x, u).unwrap_or_else(|e| panic!("predicting step {t}: {e}"));
        for (i, (&p, &m)) in plan.states[t + 1].iter().zip(&mean).enumerate() {
            assert!(
                close(p, m, 1e-9),
                "state {i} at step {}: plan {p} ≠ model {m}",
                t + 1
            );
        }
        total += cost.value(x, u);
    }
    total += cost.terminal(&plan.states[steps], nu);
    // The optimiser's objective may add terms of its own (iLQR's `½ vᵀRv` on the raw
    // input), never subtract from the cost's.
    assert!(
        plan.cost() >= total - 1e-9 * (1.0 + total.abs()),
        "plan cost {} below its trajectory's cost {total}",
        plan.cost()
    );
    assert!(
        plan.cost() <= plan.cost_history[0] * (1.0 + 1e-12) + 1e-12,
        "the plan ends above its initial cost: {:?}",
        plan.cost_history
    );

    for b in &spec.input_bounds {
        for f in [-0.9, -0.3, 0.0, 0.4, 0.95] {
            let u = 0.5 * (b.lower + b.upper) + f * 0.5 * (b.upper - b.lower);
            let back = optimizer.squash(optimizer.unsquash(u, b.lower, b.upper), b.lower, b.upper);
            assert!(close(back, u, 1e-9), "squash(unsquash({u})) = {back}");
        }
    }

    let warm = run(optimizer, Some(&plan.raw_inputs));
    assert!(
        warm.cost() <= plan.cost() * (1.0 + 1e-9) + 1e-12,
        "warm-started from its own plan it ends higher: {} > {}",
        warm.cost(),
        plan.cost()
    );
    assert_eq!(run(optimizer, None), plan, "two calls give different plans");
    let json = serde_json::to_string(optimizer).expect("the optimiser serialises");
    let back: Box<dyn TrajectoryOptimizer> =
        serde_json::from_str(&json).unwrap_or_else(|e| panic!("{json} does not deserialise: {e}"));
    assert_eq!(
        run(back.as_ref(), None),
        plan,
        "after a JSON round trip the plan differs"
    );
    plan
}
