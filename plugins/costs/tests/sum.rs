//! SumCost: the weighted sum of its terms' values and derivatives (checked by the
//! conformance kit, with an input-dependent term), read from a config, and bind errors
//! that name the term.

mod common;

use std::f64::consts::PI;

use common::{cartpole_spec, sample_points};
use ebpilco_api::testing::check_cost;
use ebpilco_api::{Cost, SystemSpec};
use ebpilco_costs::{IlqrCost, SumCost, TipCost};

const UPRIGHT: [f64; 4] = [0.0, 0.0, PI, 0.0];

fn tip_and_planner() -> SumCost {
    SumCost::new(vec![
        (2.0, Box::new(TipCost::new("tip", UPRIGHT.to_vec(), 0.4))),
        (0.5, Box::new(IlqrCost::paper_cartpole())),
    ])
}

fn bound<C: Cost>(mut cost: C, spec: &SystemSpec) -> C {
    cost.bind(spec).unwrap();
    cost
}

#[test]
fn values_are_the_weighted_sums_of_the_terms() {
    let spec = cartpole_spec();
    let sum = bound(tip_and_planner(), &spec);
    let tip = bound(TipCost::new("tip", UPRIGHT.to_vec(), 0.4), &spec);
    let planner = bound(IlqrCost::paper_cartpole(), &spec);
    let points = sample_points(1, 40, 5);
    for (x, u) in &points {
        let want = 2.0 * tip.value(x, u) + 0.5 * planner.value(x, u);
        assert!((sum.value(x, u) - want).abs() < 1e-14, "at {x:?}");
        let want = 2.0 * tip.terminal(x, 1) + 0.5 * planner.terminal(x, 1);
        assert!((sum.terminal(x, 1) - want).abs() < 1e-14, "terminal at {x:?}");
    }
    let x: Vec<f64> = points.iter().flat_map(|(x, _)| x.clone()).collect();
    let u: Vec<f64> = points.iter().flat_map(|(_, u)| u.clone()).collect();
    let mut batch = vec![0.0; points.len()];
    sum.batch_value(&x, &u, &mut batch);
    for (b, (x, u)) in batch.iter().zip(&points) {
        assert!((b - sum.value(x, u)).abs() < 1e-14);
    }
}

#[test]
fn conforms_to_the_cost_contract() {
    let spec = cartpole_spec();
    let mut points = sample_points(1, 10, 9);
    points.push((vec![0.05, 0.1, 3.0, -0.2], vec![2.0]));
    check_cost(&tip_and_planner(), &spec, &points);
}

#[test]
fn reads_from_a_config_and_names_the_broken_term() {
    let spec = cartpole_spec();
    let text = r#"
type = "SumCost"
[[terms]]
weight = 1.0
cost = { type = "TipCost", point = "tip", target = [0.0, 0.0, 3.141592653589793, 0.0], width = 0.25 }
[[terms]]
weight = 0.5
cost = { type = "TipCost", point = "elbow", target = [0.0, 0.0, 3.141592653589793, 0.0], width = 0.25 }
"#;
    let mut cost: Box<dyn Cost> = toml::from_str(text).unwrap();
    let err = cost.bind(&spec).unwrap_err().to_string();
    assert!(err.contains("terms[2].cost") && err.contains("elbow"), "{err}");

    let mut ok: Box<dyn Cost> = toml::from_str(&text.replace("\"elbow\"", "\"tip\"")).unwrap();
    ok.bind(&spec).unwrap();
    let single = bound(TipCost::new("tip", UPRIGHT.to_vec(), 0.25), &spec);
    let x = [0.1, 0.0, 2.9, 0.3];
    assert!((ok.value(&x, &[0.0]) - 1.5 * single.value(&x, &[0.0])).abs() < 1e-15);

    for (bad, expected) in [
        ("weight = 0.5", "weight = -1.0"),
        ("weight = 0.5", "weight = nan"),
    ] {
        let mut cost: Box<dyn Cost> = toml::from_str(&text.replace(bad, expected)).unwrap();
        let err = cost.bind(&spec).unwrap_err().to_string();
        assert!(
            err.contains("terms[2].weight: must be a finite number ≥ 0"),
            "{err}"
        );
    }
    let mut empty: Box<dyn Cost> = toml::from_str("type = \"SumCost\"\nterms = []\n").unwrap();
    assert!(
        empty
            .bind(&spec)
            .unwrap_err()
            .to_string()
            .contains("needs at least one term")
    );
}
