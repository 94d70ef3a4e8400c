//! Ilqr as a config table: the registered example builds and equals the defaults,
//! missing keys take defaults, unknown keys are rejected; max_iterations = 0 still
//! gives gains for the initial trajectory.

mod common;

use common::{LinearModel, QuadraticCost, spec};
use ebpilco_api::observer::Silent;
use ebpilco_api::registry::{registered, type_name_of};
use ebpilco_api::{Bounds, TrajectoryOptimizer};
use ebpilco_ilqr::Ilqr;

#[derive(serde::Deserialize)]
struct Table {
    optimizer: Box<dyn TrajectoryOptimizer>,
}

fn build(body: &str) -> Result<Box<dyn TrajectoryOptimizer>, toml::de::Error> {
    toml::from_str::<Table>(&format!("[optimizer]\n{body}")).map(|t| t.optimizer)
}

fn json(o: &dyn TrajectoryOptimizer) -> String {
    serde_json::to_string(o).unwrap()
}

#[test]
fn the_registered_example_is_the_default() {
    let info = registered()
        .into_iter()
        .find(|p| p.kind == "optimizer" && p.name == "Ilqr")
        .expect("Ilqr is registered");
    let built = build(info.example).unwrap();
    assert_eq!(type_name_of(built.as_ref()), "Ilqr");
    assert_eq!(json(built.as_ref()), json(&Ilqr::default()));
    let bare = build("type = \"Ilqr\"\n").unwrap();
    assert_eq!(json(bare.as_ref()), json(&Ilqr::default()));
    let partial = build("type = \"Ilqr\"\nsquash = false\nmax_iterations = 7\n").unwrap();
    let want = Ilqr {
        squash: false,
        max_iterations: 7,
        ..Ilqr::default()
    };
    assert_eq!(json(partial.as_ref()), json(&want));
    assert!(Ilqr::default().check().is_ok());
}

#[test]
fn unknown_keys_are_rejected() {
    let err = build("type = \"Ilqr\"\nmax_iteration = 5\n").expect_err("misspelt key accepted");
    assert!(err.to_string().contains("max_iteration"), "{err}");
}

#[test]
fn zero_iterations_return_the_initial_trajectory_with_its_gains() {
    let model = LinearModel {
        a: vec![1.0, 0.1, 0.0, 1.0],
        b: vec![0.005, 0.1],
        spec: spec(2, &[Bounds::symmetric(5.0)]),
    };
    let cost = QuadraticCost {
        q: vec![1.0, 0.0, 0.0, 0.1],
        r: vec![0.01],
        q_final: vec![10.0, 0.0, 0.0, 1.0],
    };
    let ilqr = Ilqr {
        max_iterations: 0,
        ..Ilqr::default()
    };
    let plan = ilqr
        .optimize(&model, &cost, &[1.0, 0.0], 20, None, &mut Silent)
        .unwrap();
    assert_eq!(plan.cost_history.len(), 1);
    assert_eq!(plan.stop, "max iterations");
    assert!(plan.raw_inputs.iter().flatten().all(|v| *v == 0.0));
    assert_eq!(plan.gains.len(), 20);
    assert!(
        plan.gains
            .iter()
            .all(|k| k.len() == 2 && k.iter().any(|g| *g != 0.0))
    );
    // The feedforward points downhill from the zero-input start.
    assert!(plan.feedforward[0][0] < 0.0, "{:?}", plan.feedforward[0]);
    // A clone and a JSON round trip are the same optimiser.
    let boxed: Box<dyn TrajectoryOptimizer> = Box::new(ilqr.clone());
    assert_eq!(json(boxed.clone_optimizer().as_ref()), json(&ilqr));
}
