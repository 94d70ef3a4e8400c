//! `apply --linearize-at`: a learned policy's closed loop at the pendubot's upright,
//! checked against an independent linearisation (the pendubot's Lagrangian equations
//! for two uniform 0.5 kg × 0.5 m rods, differentiated at upright and discretised
//! with the exact zero-order hold, the policy's gains by central differences; numpy
//! and scipy's `expm`), which gives the final policy kept in `tests/data/pendubot-eb-run`
//! (an EB-MC-PILCO pendubot run, its last trial; a fixed test case, not a result) the
//! eigenvalue moduli 1.020975, 0.801351, 0.791675, 0.791675.

mod common;

use common::{ebpilco, stderr, stdout};

const UPRIGHT: &str = "3.141592653589793,0,0,0";

fn report(args: &[&str]) -> serde_json::Value {
    let out = ebpilco(args);
    let text = stdout(&out);
    serde_json::from_str(text.lines().last().unwrap()).unwrap()
}

/// A JSON array of numbers.
fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn the_closed_loop_at_upright_matches_an_independent_linearisation() {
    let r = report(&[
        "apply",
        "tests/data/pendubot-eb-run",
        "--episodes",
        "1",
        "--linearize-at",
        UPRIGHT,
    ]);
    let c = &r["closed_loop"];
    assert!(c["step"].is_null(), "the RBF policy is stationary: {c}");
    let moduli = floats(&c["plant"]["moduli"]);
    // The rapier plant against rigid-body equations: within 1e-4 (the simulation's
    // own error is below 1e-3 rad over 3 s).
    for (got, want) in moduli.iter().zip([1.020975, 0.801351, 0.791675, 0.791675]) {
        assert!((got - want).abs() < 1e-4, "plant moduli {moduli:?}");
    }
    assert_eq!(c["plant"]["radius"].as_f64().unwrap(), moduli[0]);
    // The policy's gains, ∂u/∂(θ1, θ̇1, θ2, θ̇2), against central differences in numpy.
    let gains = floats(&c["gains"]);
    for (got, want) in gains.iter().zip([3.8550358, 1.60923413, 7.83743057, 1.06527785]) {
        assert!((got - want).abs() < 1e-6, "gains {gains:?}");
    }
    // The final trial kept its model: the GP's closed loop is reported too, and (the
    // model being accurate at upright) it also grows.
    let model_radius = c["model"]["radius"].as_f64().unwrap();
    assert!((model_radius - 1.05).abs() < 0.01, "model radius {model_radius}");
}

#[test]
fn a_state_of_the_wrong_length_is_an_error_naming_the_states() {
    let out = ebpilco(&[
        "apply",
        "tests/data/pendubot-eb-run",
        "--episodes",
        "1",
        "--linearize-at",
        "3.14,0,0",
    ]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("--linearize-at: 3 values for the plant's 4 states"),
        "{err}"
    );
}

#[test]
fn a_time_varying_controller_is_linearised_at_the_step_asked_for() {
    let run = "models/pendubot/results/gp-ilqr/seed1";
    let text = std::fs::read_to_string(format!("{run}/trial_009/policy.json")).unwrap();
    let controller: serde_json::Value = serde_json::from_str(&text).unwrap();
    let upright = [std::f64::consts::PI, 0.0, 0.0, 0.0];
    for step in [60usize, 89] {
        let r = report(&[
            "apply",
            run,
            "--episodes",
            "1",
            "--linearize-at",
            UPRIGHT,
            "--linearize-step",
            &step.to_string(),
        ]);
        let c = &r["closed_loop"];
        assert_eq!(c["step"].as_u64().unwrap() as usize, step);
        // u = 3.5 tanh(v / 3.5) with v = v*_t + K_t (x − x*_t): ∂u/∂x = K_t sech²(v / 3.5).
        let num = |v: &serde_json::Value| v.as_f64().unwrap();
        let (xs, k) = (&controller["states"][step], &controller["gains"][step]);
        let mut v = num(&controller["raw_inputs"][step][0]);
        for j in 0..4 {
            v += num(&k[j]) * (upright[j] - num(&xs[j]));
        }
        let slope = 1.0 - (v / 3.5).tanh().powi(2);
        for j in 0..4 {
            let (got, want) = (num(&c["gains"][j]), num(&k[j]) * slope);
            assert!(
                (got - want).abs() < 1e-8 * want.abs().max(1.0),
                "step {step} gain {j}: {got} vs {want}"
            );
        }
    }
}
