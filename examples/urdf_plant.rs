//! Adding a plant via URDF: load a URDF as a rapier2d multibody, inspect the spec it
//! derives from the joints, and simulate it.
//!
//! ```text
//! cargo run --release --example urdf_plant -- models/double_cartpole/double_cartpole.urdf
//! ```

use std::path::PathBuf;

use ebpilco::api::{Plant, rollout};
use ebpilco::rapier::{UrdfPlant, UrdfPlantConfig};

fn main() -> anyhow::Result<()> {
    let urdf = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| "models/double_cartpole/double_cartpole.urdf".into());
    // Defaults: every movable joint in tree order, the first one actuated.
    let mut plant = UrdfPlant::new(UrdfPlantConfig::new(urdf.clone()))?;
    let spec = plant.spec();
    println!("{}: joints {:?}", urdf.display(), plant.joint_names());
    println!(
        "  states {:?}\n  inputs {:?} within {:?}",
        spec.state_names, spec.input_names, spec.input_bounds
    );
    println!(
        "  angles at {:?}, position/velocity pairs {:?}",
        spec.angles, spec.position_velocity
    );

    // Tilt every hinge a little and let it go.
    let mut x0 = plant.rest_state();
    for &a in &spec.angles {
        x0[a] = 0.3;
    }
    let states = rollout(&mut plant, &x0, &vec![vec![0.0; spec.input_dim()]; 40])?;
    println!("  energy after 2 s: {:.4} J", plant.mechanical_energy());
    for (k, x) in states.iter().enumerate().step_by(10) {
        println!("  t = {:4.2} s  x = {x:.3?}", k as f64 * spec.dt);
    }
    Ok(())
}
