//! Unit-testing a trait implementation: a plant of your own, registered as a plugin
//! and checked by the conformance kit in one line.
//!
//! ```text
//! cargo run --release --example custom_plant
//! ```

use ebpilco::api::testing::check_plant;
use ebpilco::api::{Bounds, Plant, PositionVelocity, Result, SystemSpec};
use serde::{Deserialize, Serialize};

/// A torque-driven damped pendulum, θ = 0 hanging down, explicit Euler substeps.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DampedPendulum {
    /// Natural frequency squared, g / l (1/s²).
    omega2: f64,
    /// Viscous damping (1/s).
    damping: f64,
    #[serde(skip)]
    state: [f64; 2],
}

#[ebpilco::api::plugin(
    summary = "a torque-driven damped pendulum (example)",
    example = "type = \"DampedPendulum\"\nomega2 = 19.6\ndamping = 0.1"
)]
impl Plant for DampedPendulum {
    fn spec(&self) -> SystemSpec {
        SystemSpec {
            state_names: vec!["theta".into(), "theta_dot".into()],
            input_names: vec!["tau".into()],
            dt: 0.05,
            input_bounds: vec![Bounds::symmetric(2.0)],
            angles: vec![0],
            position_velocity: vec![PositionVelocity {
                position: 0,
                velocity: 1,
            }],
            chain: None,
        }
    }

    fn reset(&mut self, x0: &[f64]) -> Result<()> {
        self.spec().check_state("DampedPendulum initial state", x0)?;
        self.state.copy_from_slice(x0);
        Ok(())
    }

    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }

    fn step(&mut self, u: &[f64]) -> Result<Vec<f64>> {
        let mut tau = [0.0];
        self.spec().saturate_input("DampedPendulum input", u, &mut tau)?;
        let h = 0.05 / 50.0;
        for _ in 0..50 {
            let [th, w] = self.state;
            let acc = -self.omega2 * th.sin() - self.damping * w + tau[0];
            self.state = [th + h * w, w + h * acc];
        }
        Ok(self.state.to_vec())
    }

    fn clone_plant(&self) -> Box<dyn Plant> {
        Box::new(self.clone())
    }
}

// What `ebpilco plugins` lists for it, with a table that builds it.

fn main() {
    // Panics with the first broken contract; in a crate this is a #[test].
    check_plant(Box::new(DampedPendulum {
        omega2: 19.6,
        damping: 0.1,
        state: [0.0; 2],
    }));
    println!("DampedPendulum passes ebpilco_api::testing::check_plant");

    // A config's [plant] table builds it, as it builds the plants that ship with ebpilco.
    let info = ebpilco::api::registry::registered()
        .into_iter()
        .find(|p| p.name == "DampedPendulum")
        .expect("registered");
    let plant: Box<dyn Plant> = toml::from_str(info.example).expect("the example table builds it");
    println!("[plant] {} builds {plant:?}", info.example.replace('\n', "; "));
}
