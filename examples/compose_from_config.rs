//! Composing from config: load an experiment file, build its plant, and simulate it.
//!
//! ```text
//! cargo run --release --example compose_from_config -- models/cartpole/simulate.toml
//! ```

use std::path::PathBuf;

use ebpilco::{PlantTable, api::rollout};

fn main() -> anyhow::Result<()> {
    let config = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| "models/cartpole/simulate.toml".into());
    let mut plant = PlantTable::load(&config)?;
    let spec = plant.spec();
    println!(
        "{}: {} states {:?}, inputs {:?}, dt = {} s",
        config.display(),
        spec.state_dim(),
        spec.state_names,
        spec.input_names,
        spec.dt
    );

    // Push with the maximum force for half a second, then let go for a second.
    let push: Vec<f64> = spec.input_bounds.iter().map(|b| b.upper).collect();
    let idle = vec![0.0; spec.input_dim()];
    let inputs: Vec<Vec<f64>> = (0..30)
        .map(|k| if k < 10 { push.clone() } else { idle.clone() })
        .collect();
    let x0 = plant.rest_state();
    let states = rollout(plant.as_mut(), &x0, &inputs)?;
    for (k, x) in states.iter().enumerate().step_by(5) {
        println!("t = {:4.2} s  x = {x:.3?}", k as f64 * spec.dt);
    }
    Ok(())
}
