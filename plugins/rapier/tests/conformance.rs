//! The plant contract, the spec, config loading and serialisation.

mod common;

use std::path::Path;

use common::*;
use ebpilco_api::config::{from_toml_str, load, with_base_dir};
use ebpilco_api::testing::check_plant;
use ebpilco_api::{Bounds, Error, Plant, PositionVelocity};
use ebpilco_rapier::{UrdfPlant, UrdfPlantConfig};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
struct Doc {
    plant: Box<dyn Plant>,
}

#[test]
fn cartpole_conforms() {
    check_plant(Box::new(cartpole()));
}

#[test]
fn double_cartpole_conforms() {
    check_plant(Box::new(double_cartpole()));
}

#[test]
fn plain_rapier_conforms() {
    let mut config = cartpole_config();
    config.richardson = false;
    check_plant(Box::new(UrdfPlant::new(config).unwrap()));
}

#[test]
fn cartpole_spec_reads_like_the_ode() {
    let spec = cartpole().spec();
    assert_eq!(spec.state_names, ["p", "p_dot", "theta", "theta_dot"]);
    assert_eq!(spec.input_names, ["u"]);
    assert_eq!(spec.dt, 0.05);
    assert_eq!(spec.input_bounds, [Bounds::symmetric(10.0)]);
    assert_eq!(spec.angles, [2]);
    assert_eq!(
        spec.position_velocity,
        [
            PositionVelocity {
                position: 0,
                velocity: 1
            },
            PositionVelocity {
                position: 2,
                velocity: 3
            }
        ]
    );
    assert_eq!(cartpole().rest_state(), [0.0; 4]);
}

#[test]
fn defaults_follow_the_tree_and_the_joint_names() {
    let plant = double_cartpole();
    assert_eq!(plant.joint_names(), ["cart", "pole1", "pole2"]);
    let spec = plant.spec();
    assert_eq!(
        spec.state_names,
        ["cart", "cart_dot", "pole1", "pole1_dot", "pole2", "pole2_dot"]
    );
    assert_eq!(spec.input_names, ["cart_effort"]);
    assert_eq!(spec.angles, [2, 4]);
}

#[test]
fn joint_order_and_actuation_follow_the_config() {
    let mut config = UrdfPlantConfig::new(model("double_cartpole/double_cartpole.urdf"));
    config.joints = Some(vec!["pole2".into(), "cart".into(), "pole1".into()]);
    config.actuated = Some(vec!["pole1".into(), "cart".into()]);
    config.effort_limits.insert("pole1".into(), 2.0);
    let mut plant = UrdfPlant::new(config).unwrap();
    let spec = plant.spec();
    assert_eq!(spec.state_names[0], "pole2");
    assert_eq!(spec.angles, [0, 4]);
    assert_eq!(spec.input_names, ["pole1_effort", "cart_effort"]);
    assert_eq!(
        spec.input_bounds,
        [Bounds::symmetric(2.0), Bounds::symmetric(20.0)]
    );
    // A state written in this order reads back in this order.
    let x0 = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
    plant.reset(&x0).unwrap();
    assert_eq!(plant.state(), x0);
    // A torque on pole1 alone turns pole1 (state 4, 5) forward.
    plant.reset(&[0.0; 6]).unwrap();
    let x = plant.step(&[1.0, 0.0]).unwrap();
    assert!(x[5] > 0.0, "{x:?}");
}

#[test]
fn registered_example_builds_from_the_workspace_root() {
    let info = ebpilco_api::registry::registered()
        .into_iter()
        .find(|p| p.name == "UrdfPlant")
        .expect("UrdfPlant is registered");
    assert_eq!(info.kind, "plant");
    let src = format!("[plant]\n{}", info.example);
    let doc: Doc = with_base_dir(&workspace_root(), || {
        from_toml_str(&src, Path::new("example.toml"))
    })
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(doc.plant.spec().state_names, ["p", "p_dot", "theta", "theta_dot"]);
}

#[test]
fn model_configs_load_relative_to_their_directory() {
    for (file, states) in [
        ("cartpole/simulate-rapier.toml", 4),
        ("double_cartpole/simulate.toml", 6),
    ] {
        let doc: Doc = load(&model(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(doc.plant.spec().state_dim(), states, "{file}");
        assert_eq!(doc.plant.spec().input_names, ["u"], "{file}");
    }
}

#[test]
fn rapier_config_matches_the_ode_config_names() {
    // simulate.toml (the ODE plant) and simulate-rapier.toml must be swappable.
    let ode = std::fs::read_to_string(model("cartpole/simulate.toml")).unwrap_or_default();
    if ode.is_empty() {
        return; // the ODE config belongs to another crate and may not exist yet
    }
    let doc: Doc = load(&model("cartpole/simulate-rapier.toml")).unwrap();
    for name in doc.plant.spec().state_names {
        assert!(
            ode.contains(&format!("\"{name}\"")),
            "{name} is not in simulate.toml"
        );
    }
}

#[test]
fn the_path_is_kept_as_written() {
    // Resolved against the config's directory to read the file, but stored (and so
    // serialised) as written.
    let plant = with_base_dir(&model("cartpole"), || {
        UrdfPlant::new(UrdfPlantConfig::new("cartpole.urdf"))
    })
    .unwrap();
    assert_eq!(plant.config().urdf, Path::new("cartpole.urdf"));
}

#[test]
fn missing_file_names_the_path() {
    let err = UrdfPlant::new(UrdfPlantConfig::new("/nonexistent/robot.urdf")).unwrap_err();
    assert!(matches!(err, Error::Io { .. }), "{err:?}");
    assert!(err.to_string().contains("/nonexistent/robot.urdf"), "{err}");
    // Through a config file the message names the file and the plant table.
    let src = "[plant]\ntype = \"UrdfPlant\"\nurdf = \"no-such.urdf\"\n";
    let err = with_base_dir(Path::new("/tmp"), || {
        from_toml_str::<Doc>(src, Path::new("bad.toml"))
    })
    .unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("bad.toml") && text.contains("/tmp/no-such.urdf"),
        "{text}"
    );
}

#[test]
fn unknown_config_keys_are_rejected() {
    let src = "[plant]\ntype = \"UrdfPlant\"\nurdf = \"cartpole.urdf\"\nsubstep = 5\n";
    let err = with_base_dir(&model("cartpole"), || {
        from_toml_str::<Doc>(src, Path::new("bad.toml"))
    })
    .unwrap_err();
    assert!(err.to_string().contains("substep"), "{err}");
}

#[test]
fn clone_copies_the_current_state() {
    let mut plant = cartpole();
    plant.reset(&[0.1, 0.2, 0.3, 0.4]).unwrap();
    plant.step(&[3.0]).unwrap();
    let copy = plant.clone_plant();
    assert_eq!(copy.state(), plant.state());
}
