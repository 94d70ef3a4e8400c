//! MC-PILCO's divergence guards: an optimisation that drives the particle cost up
//! ends with the parameters of its best step when `revert_ratio` is on, and with its
//! last parameters (the reference) when it is off; with `backtrack_ratio` it goes
//! back to its best parameters at the first step that exceeds the ratio; with
//! `accept_particles` it ends with its start unless its end costs less on common draws;
//! with `common_draws` every step simulates the same particles; with `plateau_window`
//! it ends once the windowed mean particle cost stops falling.

use ebpilco::api::observer::Silent;
use ebpilco::api::{Cost, CostExpansion, DynamicsModel, Plant, Policy, Result, SystemSpec};
use ebpilco::gp::SpeedIntegrationGp;
use ebpilco::mcpilco::{McPilco, OptimizationReport, Task};
use ebpilco::plants::CartPoleOde;
use ebpilco::policies::RbfPolicy;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A cost whose reverse pass points uphill: Adam then climbs the particle cost,
/// the divergence the guard is for.
#[derive(Debug, Serialize, Deserialize)]
struct UphillCost {
    inner: Box<dyn Cost>,
}

#[typetag::serde]
impl Cost for UphillCost {
    fn bind(&mut self, spec: &SystemSpec) -> Result<()> {
        self.inner.bind(spec)
    }
    fn value(&self, x: &[f64], u: &[f64]) -> f64 {
        self.inner.value(x, u)
    }
    fn batch_backward(&self, x: &[f64], u: &[f64], d_c: &[f64], d_x: &mut [f64], d_u: &mut [f64]) {
        let (mut gx, mut gu) = (vec![0.0; d_x.len()], vec![0.0; d_u.len()]);
        self.inner.batch_backward(x, u, d_c, &mut gx, &mut gu);
        d_x.iter_mut().zip(&gx).for_each(|(d, g)| *d -= g);
        d_u.iter_mut().zip(&gu).for_each(|(d, g)| *d -= g);
    }
    fn expand(&self, x: &[f64], u: &[f64]) -> CostExpansion {
        self.inner.expand(x, u)
    }
    fn clone_cost(&self) -> Box<dyn Cost> {
        Box::new(UphillCost {
            inner: self.inner.clone_cost(),
        })
    }
}

/// Runs `settings` on a copy of `initial` (seed 11, 30 steps from the origin).
fn optimize(
    settings: &McPilco,
    initial: &RbfPolicy,
    model: &dyn DynamicsModel,
    cost: &dyn Cost,
    spec: &SystemSpec,
) -> (RbfPolicy, OptimizationReport) {
    let mut policy = initial.clone();
    let report = settings
        .optimize(
            &mut policy,
            &Task {
                model,
                cost,
                spec,
                x0_mean: &[0.0; 4],
                x0_std: &[1e-4f64.sqrt(); 4],
                steps: 30,
            },
            true,
            &mut ChaCha8Rng::seed_from_u64(11),
            &mut Silent,
        )
        .unwrap();
    (policy, report)
}

/// Constant-learning-rate settings (one schedule stage) without dropout.
fn settings(lr: f64, steps: usize, revert_ratio: f64) -> McPilco {
    McPilco {
        particles: 20,
        lr,
        lr_min: lr,
        first_steps: steps,
        dropout: 0.0,
        revert_ratio,
        ..McPilco::default()
    }
}

/// A fitted cart-pole GP, a 20-basis policy and the saturating swing-up cost.
fn setup() -> (SpeedIntegrationGp, RbfPolicy, SystemSpec, Box<dyn Cost>) {
    let mut plant = CartPoleOde::default();
    let spec = Plant::spec(&plant);
    let data = ebpilco::synthetic::random_rollouts(&mut plant, 1, 60, 0.01, 0.01, 5).unwrap();
    let mut model = SpeedIntegrationGp::default();
    model.fit(&spec, &data, &mut Silent).unwrap();
    let mut initial = RbfPolicy {
        basis: 20,
        learned: None,
    };
    initial
        .initialize(&spec, &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap();
    let saturating: Box<dyn Cost> = serde_json::from_str(r#"{"type":"SaturatingCost","entries":[2,0],"target":[3.141592653589793,0.0],"lengthscales":[3.0,1.0],"absolute":[true,false]}"#).unwrap();
    (model, initial, spec, saturating)
}

#[test]
fn the_divergence_guard_restores_the_best_step() {
    let (model, initial, spec, saturating_cost) = setup();
    let saturating = || saturating_cost.clone_cost();
    let uphill = UphillCost { inner: saturating() };

    let (last, off) = optimize(&settings(0.05, 150, 0.0), &initial, &model, &uphill, &spec);
    let (first_j, last_j) = (off.costs[0].0, off.costs.last().unwrap().0);
    let best_j = off.costs.iter().map(|c| c.0).fold(f64::INFINITY, f64::min);
    assert!(
        last_j > 1.2 * best_j,
        "the climb must be a divergence: {first_j} → {last_j}, best {best_j}"
    );
    assert_eq!(off.reverted_to_step, None);
    assert_ne!(last.parameters(), initial.parameters());

    // Same seed, same steps: the guard only changes which parameters are kept.
    let (guarded, on) = optimize(&settings(0.05, 150, 1.2), &initial, &model, &uphill, &spec);
    assert_eq!(on.costs, off.costs);
    let k = on.reverted_to_step.expect("the guard must act");
    assert_eq!(on.costs[k].0, best_j);
    assert!(on.stop.contains(&format!("reverted to step {k}")), "{}", on.stop);
    // Step k's cost was evaluated at the parameters before its update: replaying
    // the first k updates of the unguarded run must give them back.
    let (replayed, _) = optimize(&settings(0.05, k, 0.0), &initial, &model, &uphill, &spec);
    assert_eq!(guarded.parameters(), replayed.parameters());

    // A converged optimisation (the cost going down) keeps its last parameters.
    let (_, descent) = optimize(
        &settings(0.01, 60, 1.2),
        &initial,
        &model,
        saturating().as_ref(),
        &spec,
    );
    assert!(
        descent.costs.last().unwrap().0 < descent.costs[0].0,
        "{:?}",
        descent.costs
    );
    assert_eq!(descent.reverted_to_step, None);
}

#[test]
fn the_cliff_guard_goes_back_to_the_best_step_and_leaves_a_descent_alone() {
    let (model, initial, spec, saturating) = setup();
    let uphill = UphillCost {
        inner: saturating.clone_cost(),
    };
    let with = |lr: f64, steps: usize, backtrack: f64| McPilco {
        lr_min: lr / 4.0,
        backtrack_ratio: backtrack,
        ..settings(lr, steps, 0.0)
    };
    let (_, off) = optimize(&with(0.05, 150, 0.0), &initial, &model, &uphill, &spec);
    assert_eq!(off.backtracks, 0);
    // The first step whose cost exceeds 1.1 × the best before it.
    let j: Vec<f64> = off.costs.iter().map(|c| c.0).collect();
    let k0 = (1..j.len())
        .find(|&k| j[k] > 1.1 * j[..k].iter().copied().fold(f64::INFINITY, f64::min))
        .expect("the climb must cross 1.1 × its best");
    let best_k = (0..k0).min_by(|&a, &b| j[a].total_cmp(&j[b])).unwrap();

    // Up to k0 the guarded run is the unguarded one; at k0 it returns to the
    // parameters step best_k was evaluated at (those after best_k updates).
    let (guarded, on) = optimize(&with(0.05, k0 + 1, 1.1), &initial, &model, &uphill, &spec);
    assert_eq!(on.backtracks, 1);
    assert_eq!(on.costs[..=k0], off.costs[..=k0]);
    let (replayed, _) = optimize(&with(0.05, best_k, 0.0), &initial, &model, &uphill, &spec);
    assert_eq!(guarded.parameters(), replayed.parameters());

    // Over the whole budget it keeps going back (at a smaller rate) instead of climbing.
    let (_, whole) = optimize(&with(0.05, 150, 1.1), &initial, &model, &uphill, &spec);
    assert!(whole.backtracks >= 2, "{}", whole.backtracks);
    let last = whole.costs.last().unwrap().0;
    assert!(
        last < *j.last().unwrap(),
        "guarded {last} vs unguarded {}",
        j.last().unwrap()
    );

    // A descent never exceeds its best by 10 %: same costs as without the guard.
    let (_, plain) = optimize(&with(0.01, 60, 0.0), &initial, &model, saturating.as_ref(), &spec);
    let (_, guarded) = optimize(&with(0.01, 60, 1.1), &initial, &model, saturating.as_ref(), &spec);
    assert_eq!(guarded.backtracks, 0);
    assert_eq!(guarded.costs, plain.costs);
}

#[test]
fn the_acceptance_test_keeps_the_start_unless_the_end_costs_less_on_common_draws() {
    let (model, initial, spec, saturating) = setup();
    let uphill = UphillCost {
        inner: saturating.clone_cost(),
    };
    let with = |lr: f64, steps: usize, accept: usize| McPilco {
        accept_particles: accept,
        ..settings(lr, steps, 0.0)
    };

    // A climb: the test returns to the start, bit for bit; the steps are those of
    // the run without the test.
    let (_, plain) = optimize(&with(0.05, 100, 0), &initial, &model, &uphill, &spec);
    assert_eq!(plain.acceptance, None);
    let (kept, on) = optimize(&with(0.05, 100, 200), &initial, &model, &uphill, &spec);
    assert_eq!(on.costs, plain.costs);
    let a = on.acceptance.expect("the test must run");
    assert!(a.kept_start() && a.end_cost > 1.2 * a.start_cost, "{a:?}");
    assert_eq!(kept.parameters(), initial.parameters());
    assert!(on.stop.contains("kept the start"), "{}", on.stop);

    // A descent: it keeps the end, which is the unguarded run's last parameters.
    let (last, _) = optimize(&with(0.01, 60, 0), &initial, &model, saturating.as_ref(), &spec);
    let (accepted, on) = optimize(&with(0.01, 60, 200), &initial, &model, saturating.as_ref(), &spec);
    let a = on.acceptance.expect("the test must run");
    assert!(!a.kept_start() && a.end_cost < a.start_cost, "{a:?}");
    assert_eq!(accepted.parameters(), last.parameters());

    // The two costs are of common draws: with no step taken, end and start are the
    // same parameters and cost the same to the last bit (independent draws of 200
    // particles would differ).
    let (same, none) = optimize(&with(0.01, 0, 200), &initial, &model, saturating.as_ref(), &spec);
    let c = none.acceptance.unwrap();
    assert_eq!(c.start_cost, c.end_cost);
    assert!(c.kept_start());
    assert_eq!(same.parameters(), initial.parameters());
}

#[test]
fn common_draws_make_the_particle_cost_a_function_of_the_parameters() {
    let (model, initial, spec, saturating) = setup();
    let uphill = UphillCost {
        inner: saturating.clone_cost(),
    };
    let with = |common: bool, backtrack: f64| McPilco {
        lr_min: 0.05 / 4.0,
        backtrack_ratio: backtrack,
        common_draws: common,
        ..settings(0.05, 150, 0.0)
    };
    // After a backtrack the next step evaluates the best step's parameters again: on
    // common draws it costs what that step cost, to the last bit; on fresh draws it
    // does not (20 particles drawn anew).
    let next_after_backtrack = |report: &OptimizationReport| {
        let j: Vec<f64> = report.costs.iter().map(|c| c.0).collect();
        let k = (1..j.len())
            .find(|&k| j[k] > 1.1 * j[..k].iter().copied().fold(f64::INFINITY, f64::min))
            .expect("the climb must cross 1.1 × its best");
        let best = j[..k].iter().copied().fold(f64::INFINITY, f64::min);
        (best, j[k + 1])
    };
    let (_, common) = optimize(&with(true, 1.1), &initial, &model, &uphill, &spec);
    assert!(common.backtracks >= 1);
    let (best, again) = next_after_backtrack(&common);
    assert_eq!(again, best);
    let (_, fresh) = optimize(&with(false, 1.1), &initial, &model, &uphill, &spec);
    let (best, again) = next_after_backtrack(&fresh);
    assert_ne!(again, best);

    // A descent on one deterministic objective at a small rate: every step lowers the
    // particle cost, which fresh draws do not (their estimate moves with the draws).
    let small = |common: bool| McPilco {
        common_draws: common,
        ..settings(0.002, 40, 0.0)
    };
    let rises = |r: &OptimizationReport| r.costs.windows(2).filter(|w| w[1].0 > w[0].0).count();
    let (_, common) = optimize(&small(true), &initial, &model, saturating.as_ref(), &spec);
    let (_, fresh) = optimize(&small(false), &initial, &model, saturating.as_ref(), &spec);
    assert_eq!(rises(&common), 0, "{:?}", common.costs);
    assert!(rises(&fresh) > 0, "{:?}", fresh.costs);
}

#[test]
fn the_plateau_stop_ends_when_the_windowed_mean_cost_stops_falling() {
    let (model, initial, spec, saturating) = setup();
    let with = |window: usize, tolerance: f64, steps: usize| McPilco {
        plateau_window: window,
        plateau_tolerance: tolerance,
        ..settings(0.01, steps, 0.0)
    };
    let run = |window: usize, tolerance: f64, steps: usize| {
        optimize(
            &with(window, tolerance, steps),
            &initial,
            &model,
            saturating.as_ref(),
            &spec,
        )
    };
    let (_, plain) = run(0, 0.0, 60);
    let j: Vec<f64> = plain.costs.iter().map(|c| c.0).collect();
    let mean = |c: &[f64]| c.iter().sum::<f64>() / c.len() as f64;
    let fall = (mean(&j[0..10]) - mean(&j[10..20])) / mean(&j[0..10]);
    assert!(fall > 0.0, "the descent must lower the windowed mean: {j:?}");

    // A tolerance above the fall ends the optimisation at the end of the second
    // window, with the costs of the run without the stop and the parameters its
    // cost was evaluated at (those after 19 updates).
    let (stopped, on) = run(10, 2.0 * fall, 60);
    assert_eq!(on.steps, 20);
    assert_eq!(on.costs[..], plain.costs[..20]);
    assert!(on.stop.starts_with("plateau after 20 steps"), "{}", on.stop);
    let (replayed, _) = run(0, 0.0, 19);
    assert_eq!(stopped.parameters(), replayed.parameters());

    // A tolerance below the fall lets it run on: the same costs as without the stop
    // until the first window pair whose fall is below the tolerance.
    let (_, finer) = run(10, 0.5 * fall, 60);
    assert!(finer.steps > 20, "{}", finer.stop);
    assert_eq!(finer.costs[..], plain.costs[..finer.steps]);
    let n = finer.steps;
    if n < 60 {
        let (b, l) = (mean(&j[n - 20..n - 10]), mean(&j[n - 10..n]));
        assert!(
            b - l < 0.5 * fall * b,
            "stopped at {n} with a fall of {}",
            (b - l) / b
        );
    }

    // The tolerance is a fraction of the mean cost.
    let bad = McPilco {
        plateau_tolerance: 1.5,
        ..with(10, 0.0, 60)
    };
    let err = bad.check().unwrap_err().to_string();
    assert!(
        err.contains("plateau_tolerance") && err.contains("[0, 1)"),
        "{err}"
    );
}
