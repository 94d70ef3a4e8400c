//! [`check_plant`].

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::plant::{Plant, rollout};
use crate::spec::Bounds;

/// Number of control steps in the rollouts of [`check_plant`].
const CHECK_STEPS: usize = 40;

/// Checks the [`Plant`] contract:
/// - the spec is consistent and the rest state has the spec's dimension;
/// - `reset` puts the plant exactly into the given state;
/// - `step` returns finite states of the right dimension, equal to `state()` after it;
/// - `reset` then the same inputs gives bit-identical states (determinism);
/// - inputs outside the bounds are saturated (same result as the bound);
/// - wrong dimensions and NaN in `reset` or `step` are errors, not panics;
/// - the plant survives a serde round trip through JSON and TOML and the copy
///   reproduces the rollout; `clone_plant` does too.
pub fn check_plant(mut plant: Box<dyn Plant>) {
    let spec = plant.spec();
    spec.check()
        .unwrap_or_else(|e| panic!("spec of {plant:?} is inconsistent: {e}"));
    let (nx, nu) = (spec.state_dim(), spec.input_dim());
    let rest = plant.rest_state();
    assert_eq!(
        rest.len(),
        nx,
        "rest_state has {} entries, spec has {nx} states",
        rest.len()
    );

    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let inputs: Vec<Vec<f64>> = (0..CHECK_STEPS)
        .map(|_| Bounds::uniform_input(&spec.input_bounds, &mut rng))
        .collect();
    let mut x0 = rest.clone();
    for v in &mut x0 {
        *v += rng.random_range(-0.1..0.1);
    }

    plant.reset(&x0).expect("reset to a valid state failed");
    let back = plant.state();
    assert!(
        back.iter()
            .zip(&x0)
            .all(|(a, b)| (a - b).abs() <= 1e-12 * (1.0 + b.abs())),
        "reset({x0:?}) then state() gave {back:?}"
    );
    let first = rollout(plant.as_mut(), &x0, &inputs).expect("rollout with valid inputs failed");
    assert_eq!(first.len(), CHECK_STEPS + 1);
    for (t, x) in first.iter().enumerate() {
        assert_eq!(
            x.len(),
            nx,
            "state at step {t} has {} entries, spec has {nx}",
            x.len()
        );
        assert!(
            x.iter().all(|v| v.is_finite()),
            "state at step {t} is not finite: {x:?}"
        );
    }
    assert_eq!(
        plant.state(),
        first[CHECK_STEPS],
        "state() differs from the last step's result"
    );
    assert_ne!(
        first[0], first[CHECK_STEPS],
        "the state did not change under {CHECK_STEPS} random inputs"
    );

    let second = rollout(plant.as_mut(), &x0, &inputs).unwrap();
    assert_eq!(first, second, "reset + the same inputs gave different states");

    // Saturation: twice the bound acts like the bound.
    let over: Vec<f64> = spec
        .input_bounds
        .iter()
        .map(|b| 2.0 * b.upper - b.lower)
        .collect();
    let at: Vec<f64> = spec.input_bounds.iter().map(|b| b.upper).collect();
    plant.reset(&x0).unwrap();
    let a = plant.step(&over).unwrap();
    plant.reset(&x0).unwrap();
    let b = plant.step(&at).unwrap();
    assert_eq!(a, b, "inputs beyond the upper bound are not saturated");

    // Bad inputs are errors, and leave the plant usable.
    assert!(
        plant.step(&vec![0.0; nu + 1]).is_err(),
        "step accepted {} inputs",
        nu + 1
    );
    let mut nan_u = vec![0.0; nu];
    nan_u[0] = f64::NAN;
    assert!(plant.step(&nan_u).is_err(), "step accepted a NaN input");
    assert!(
        plant.reset(&vec![0.0; nx + 1]).is_err(),
        "reset accepted {} states",
        nx + 1
    );
    let mut nan_x = rest.clone();
    nan_x[0] = f64::NAN;
    assert!(plant.reset(&nan_x).is_err(), "reset accepted a NaN state");

    // Serde round trips and clones reproduce the rollout.
    let json = serde_json::to_string(plant.as_ref()).expect("plant does not serialise to JSON");
    let mut from_json: Box<dyn Plant> = serde_json::from_str(&json)
        .unwrap_or_else(|e| panic!("plant does not deserialise from its JSON {json}: {e}"));
    assert_eq!(
        serde_json::to_string(from_json.as_ref()).unwrap(),
        json,
        "JSON round trip changed the plant"
    );
    assert_eq!(
        rollout(from_json.as_mut(), &x0, &inputs).unwrap(),
        first,
        "JSON copy differs"
    );

    #[derive(serde::Serialize, serde::Deserialize)]
    struct Doc {
        plant: Box<dyn Plant>,
    }
    let text = toml::to_string(&Doc {
        plant: plant.clone_plant(),
    })
    .expect("plant does not serialise to TOML");
    let mut from_toml = toml::from_str::<Doc>(&text)
        .unwrap_or_else(|e| panic!("plant does not deserialise from its TOML\n{text}\n{e}"))
        .plant;
    assert_eq!(
        rollout(from_toml.as_mut(), &x0, &inputs).unwrap(),
        first,
        "TOML copy differs"
    );

    let mut copy = plant.clone_plant();
    assert_eq!(
        rollout(copy.as_mut(), &x0, &inputs).unwrap(),
        first,
        "clone_plant copy differs"
    );
}
