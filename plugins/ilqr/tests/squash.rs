//! The squashing `s(v) = c + h tanh((v − c)/h)`: derivatives against finite
//! differences, the inverse, the trait's squash/unsquash, and plans on a
//! linear-quadratic problem whose unconstrained optimum violates tight bounds.

mod common;

use common::{LinearModel, QuadraticCost, lqr, spec};
use ebpilco_api::observer::Silent;
use ebpilco_api::{Bounds, Cost, DynamicsModel, TrajectoryOptimizer};
use ebpilco_ilqr::{Ilqr, Squashing};

const BOUNDS: [(f64, f64); 4] = [(-10.0, 10.0), (-0.5, 0.5), (-0.2, 0.6), (1.0, 3.0)];

#[test]
fn derivatives_match_finite_differences() {
    let mut worst = (0.0f64, 0.0f64);
    for (lo, hi) in BOUNDS {
        let s = Squashing::new(lo, hi);
        let h = 0.5 * (hi - lo);
        for k in -12..=12 {
            let v = s.center + 0.25 * k as f64 * h;
            let (value, d1, d2) = s.derivatives(v);
            assert_eq!(value, s.value(v));
            let e = 1e-4 * h;
            let fd1 = (s.value(v + e) - s.value(v - e)) / (2.0 * e);
            let fd2 = (s.derivatives(v + e).1 - s.derivatives(v - e).1) / (2.0 * e);
            let (e1, e2) = ((d1 - fd1).abs(), (d2 - fd2).abs() * h);
            worst = (worst.0.max(e1), worst.1.max(e2));
            assert!(e1 < 1e-8, "s' at v = {v} for [{lo}, {hi}]: {d1} vs {fd1}");
            assert!(e2 < 1e-7, "s'' at v = {v} for [{lo}, {hi}]: {d2} vs {fd2}");
            // The paper's forms: s' = 1 − tanh², s'' = −2 (s − c) s' / h².
            assert!((d2 - (-2.0 * (value - s.center) * d1 / (h * h))).abs() < 1e-14);
            assert!(value > lo && value < hi || (value - lo).abs() < 1e-12 || (value - hi).abs() < 1e-12);
        }
        // Identity to first order at the midpoint.
        assert_eq!(s.derivatives(s.center), (s.center, 1.0, 0.0));
    }
    eprintln!(
        "worst |s' − fd| {:.1e}, worst h |s'' − fd| {:.1e}",
        worst.0, worst.1
    );
}

#[test]
fn symmetric_bounds_give_the_papers_u_max_tanh() {
    let s = Squashing::new(-10.0, 10.0);
    for v in [-30.0, -3.0, 0.0, 0.7, 12.0] {
        assert!((s.value(v) - 10.0 * (v / 10.0f64).tanh()).abs() < 1e-14);
        let (u, d1, _) = s.derivatives(v);
        // s'(u) = (u_max² − s²) / u_max².
        assert!((d1 - (100.0 - u * u) / 100.0).abs() < 1e-14);
    }
}

#[test]
fn unsquash_inverts_squash() {
    let ilqr = Ilqr::default();
    for (lo, hi) in BOUNDS {
        let s = Squashing::new(lo, hi);
        for k in -12..=12 {
            let v = s.center + 0.25 * k as f64 * s.half_range;
            let u = ilqr.squash(v, lo, hi);
            assert_eq!(u, s.value(v));
            let back = ilqr.unsquash(u, lo, hi);
            assert!(
                (back - v).abs() < 1e-9 * (1.0 + v.abs()),
                "[{lo}, {hi}]: {v} → {u} → {back}"
            );
        }
        // At and beyond the bounds the inverse stays finite (clamped argument).
        for u in [lo, hi, lo - 1.0, hi + 1.0] {
            let v = ilqr.unsquash(u, lo, hi);
            assert!(v.is_finite(), "unsquash({u}) = {v}");
            assert!((ilqr.squash(v, lo, hi) - u.clamp(lo, hi)).abs() < 1e-11);
        }
    }
    let identity = Ilqr {
        squash: false,
        ..Ilqr::default()
    };
    assert_eq!(identity.squash(25.0, -1.0, 1.0), 25.0);
    assert_eq!(identity.unsquash(-7.0, -1.0, 1.0), -7.0);
}

/// The double integrator from `[2, 0]` with inputs limited to `bounds`: the LQR
/// solution needs about ±1.5, far outside `[−0.5, 0.5]`.
fn tight(bounds: Bounds) -> (LinearModel, QuadraticCost) {
    let model = LinearModel {
        a: vec![1.0, 0.1, 0.0, 1.0],
        b: vec![0.005, 0.1],
        spec: spec(2, &[bounds]),
    };
    let cost = QuadraticCost {
        q: vec![1.0, 0.0, 0.0, 0.1],
        r: vec![0.01],
        q_final: vec![10.0, 0.0, 0.0, 1.0],
    };
    (model, cost)
}

/// The total cost of applying `inputs` from `x0` (without the raw-input term).
fn total_cost(model: &LinearModel, cost: &QuadraticCost, x0: &[f64], inputs: &[Vec<f64>]) -> f64 {
    let mut x = x0.to_vec();
    let mut j = 0.0;
    for u in inputs {
        j += cost.value(&x, u);
        x = model.step(&x, u);
    }
    j + cost.terminal(&x, 1)
}

#[test]
fn plans_respect_tight_bounds_and_beat_zero_input() {
    let x0 = [2.0, 0.0];
    for bounds in [
        Bounds::symmetric(0.5),
        Bounds {
            lower: -0.8,
            upper: 0.3,
        },
    ] {
        let (model, cost) = tight(bounds);
        let unconstrained = lqr(&model, &cost, &x0, 50).inputs;
        let peak = unconstrained.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(peak > 1.0, "the bounds must bind: LQR peaks at {peak}");

        let plan = Ilqr::default()
            .optimize(&model, &cost, &x0, 50, None, &mut Silent)
            .unwrap();
        let (lowest, highest) = plan
            .inputs
            .iter()
            .flatten()
            .fold((f64::MAX, f64::MIN), |(lo, hi), &u| (lo.min(u), hi.max(u)));
        // Inside the bounds (tanh may round to a bound once it saturates in f64).
        assert!(
            lowest >= bounds.lower && highest <= bounds.upper,
            "inputs in [{lowest}, {highest}]"
        );
        let zero = total_cost(&model, &cost, &x0, &vec![vec![0.0]; 50]);
        let planned = total_cost(&model, &cost, &x0, &plan.inputs);
        eprintln!(
            "bounds [{}, {}]: inputs in [{lowest:.4}, {highest:.4}], cost {planned:.4} vs zero input \
             {zero:.4}, J {:.4}, {} iterations, stop {}",
            bounds.lower,
            bounds.upper,
            plan.cost(),
            plan.cost_history.len() - 1,
            plan.stop
        );
        assert!(planned < 0.5 * zero, "{planned} vs {zero}");
        // The bound is used: the input saturates early on.
        assert!(lowest < bounds.lower + 0.05 * (bounds.upper - bounds.lower));
        // J = state/input cost + ½ R Σ v² (R = 1e-3 by default).
        let raw: f64 = plan.raw_inputs.iter().flatten().map(|v| 0.5e-3 * v * v).sum();
        assert!((plan.cost() - planned - raw).abs() < 1e-9 * plan.cost());
        // The start is zero raw input, i.e. the applied input s(0) (0 for symmetric bounds).
        let s0 = Squashing::from_bounds(&bounds).value(0.0);
        let start = total_cost(&model, &cost, &x0, &vec![vec![s0]; 50]);
        assert!((plan.cost_history[0] - start).abs() < 1e-12 * start);
        // Applied = s(raw), and the states are the model's rollout of the applied inputs.
        for (u, v) in plan.inputs.iter().zip(&plan.raw_inputs) {
            assert_eq!(u[0], Ilqr::default().squash(v[0], bounds.lower, bounds.upper));
        }
        let mut x = x0.to_vec();
        for (t, u) in plan.inputs.iter().enumerate() {
            x = model.step(&x, u);
            assert!((x[0] - plan.states[t + 1][0]).abs() < 1e-12);
        }
        // The cost never increases over iterations.
        assert!(plan.cost_history.windows(2).all(|w| w[1] <= w[0]));
    }
}

#[test]
fn without_squashing_the_model_sees_the_raw_inputs() {
    let (model, cost) = tight(Bounds::symmetric(0.5));
    let plain = Ilqr {
        squash: false,
        ..Ilqr::default()
    };
    let plan = plain
        .optimize(&model, &cost, &[2.0, 0.0], 50, None, &mut Silent)
        .unwrap();
    assert_eq!(plan.inputs, plan.raw_inputs);
    // This model does not saturate, so the plan exceeds the (ignored) bounds.
    assert!(plan.inputs.iter().flatten().any(|u| u.abs() > 0.5));
    assert!(model.spec().is_some());
}
