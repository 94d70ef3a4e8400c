//! The [`Plant`] trait: the system being controlled.

use std::path::PathBuf;

use crate::error::Result;
use crate::spec::SystemSpec;

/// The system being controlled — "the real robot" of a learning experiment.
///
/// A plant is a stateful simulator (or a driver for hardware). It holds its input
/// constant over one sample time (zero-order hold) and reports the true state;
/// measurement noise is the experiment runner's business, not the plant's.
///
/// Plants are plugins: a TOML table `[plant] type = "CartPoleOde"` deserialises into a
/// `Box<dyn Plant>`, and a plant serialises back to the table that rebuilds it.
///
/// # Contract (checked by [`crate::testing::check_plant`])
/// - [`spec`](Self::spec) is consistent ([`SystemSpec::check`]) and constant;
/// - [`reset`](Self::reset) then the same inputs gives bit-identical states;
/// - `step` rejects inputs of the wrong length or with NaN, and saturates inputs
///   outside [`SystemSpec::input_bounds`];
/// - a serde round trip gives a plant that produces the same rollouts.
///
/// # Example
///
/// A point mass on a frictionless rail (position, velocity; a force of ±1 N), stepped
/// exactly under the zero-order hold, passing the conformance kit:
///
/// ```
/// use ebpilco_api::spec::{Bounds, PositionVelocity, SystemSpec};
/// use ebpilco_api::{Plant, Result};
/// use serde::{Deserialize, Serialize};
///
/// #[derive(Debug, Clone, Serialize, Deserialize)]
/// #[serde(deny_unknown_fields)]
/// struct PointMass {
///     mass: f64,
///     #[serde(skip)]
///     x: [f64; 2],
/// }
///
/// #[ebpilco_api::plugin(summary = "a unit point mass pushed along a line", example = "type = \"PointMass\"\nmass = 1.0\n")]
/// impl Plant for PointMass {
///     fn spec(&self) -> SystemSpec {
///         SystemSpec {
///             state_names: vec!["p".into(), "p_dot".into()],
///             input_names: vec!["force".into()],
///             dt: 0.05,
///             input_bounds: vec![Bounds::symmetric(1.0)],
///             angles: vec![],
///             position_velocity: vec![PositionVelocity { position: 0, velocity: 1 }],
///             chain: None,
///         }
///     }
///     fn reset(&mut self, x0: &[f64]) -> Result<()> {
///         self.spec().check_state("PointMass reset", x0)?;
///         self.x = [x0[0], x0[1]];
///         Ok(())
///     }
///     fn state(&self) -> Vec<f64> {
///         self.x.to_vec()
///     }
///     fn step(&mut self, u: &[f64]) -> Result<Vec<f64>> {
///         let spec = self.spec();
///         let mut f = [0.0];
///         spec.saturate_input("PointMass input", u, &mut f)?;
///         let (a, dt) = (f[0] / self.mass, spec.dt);
///         self.x = [self.x[0] + self.x[1] * dt + 0.5 * a * dt * dt, self.x[1] + a * dt];
///         Ok(self.x.to_vec())
///     }
///     fn clone_plant(&self) -> Box<dyn Plant> {
///         Box::new(self.clone())
///     }
/// }
///
/// ebpilco_api::testing::check_plant(Box::new(PointMass { mass: 2.0, x: [0.0; 2] }));
/// ```
#[typetag::serde(tag = "type")]
pub trait Plant: std::fmt::Debug + Send {
    /// Names, sample time, input bounds and structure of the system.
    fn spec(&self) -> SystemSpec;

    /// The state the plant starts in before any [`reset`](Self::reset): at rest in
    /// its stable equilibrium (for the cart-pole: centred, pole hanging down).
    fn rest_state(&self) -> Vec<f64> {
        vec![0.0; self.spec().state_dim()]
    }

    /// Puts the plant into state `x0`.
    fn reset(&mut self, x0: &[f64]) -> Result<()>;

    /// The current (true, noise-free) state.
    fn state(&self) -> Vec<f64>;

    /// Holds `u` (saturated into the input bounds) for one sample time and returns
    /// the state at the end of it.
    fn step(&mut self, u: &[f64]) -> Result<Vec<f64>>;

    /// A boxed copy, current state included.
    fn clone_plant(&self) -> Box<dyn Plant>;

    /// The files the plant was built from besides its config table (a URDF, say),
    /// as the paths they were read from. A run folder keeps a copy of each beside
    /// its `config.toml`, so that the folder alone rebuilds the plant, wherever it is
    /// moved (see [`relocate_assets`](Self::relocate_assets)). Default: none.
    fn asset_files(&self) -> Vec<PathBuf> {
        Vec::new()
    }

    /// Makes the plant serialise `names[i]` (a path relative to the config it is
    /// written into) as the path of `asset_files()[i]`; the plant itself, already
    /// built, does not change. Errors if `names` does not match the assets. Default:
    /// a plant without assets accepts only an empty list.
    fn relocate_assets(&mut self, names: &[PathBuf]) -> Result<()> {
        if names.is_empty() {
            Ok(())
        } else {
            Err(crate::Error::invalid(
                "relocate_assets",
                format!("the plant has no asset files, got {} name(s)", names.len()),
            ))
        }
    }
}

impl Clone for Box<dyn Plant> {
    fn clone(&self) -> Self {
        self.clone_plant()
    }
}

/// Resets `plant` to `x0` and applies `inputs` (one row per control step).
///
/// Returns the visited states including `x0`, so `inputs.len() + 1` rows.
pub fn rollout(plant: &mut dyn Plant, x0: &[f64], inputs: &[Vec<f64>]) -> Result<Vec<Vec<f64>>> {
    plant.reset(x0)?;
    let dt = plant.spec().dt;
    let mut states = Vec::with_capacity(inputs.len() + 1);
    states.push(finite_state(plant.state(), 0, dt)?);
    for (k, u) in inputs.iter().enumerate() {
        states.push(finite_state(plant.step(u)?, k + 1, dt)?);
    }
    Ok(states)
}

/// `x`, the plant's state after `step` steps of `dt` s, or an error when an entry is
/// not finite: a NaN or infinite state (extreme parameters or initial state) would
/// otherwise flow silently into every result computed from it.
///
/// ```
/// use ebpilco_api::plant::finite_state;
/// assert!(finite_state(vec![0.0, 1.0], 3, 0.05).is_ok());
/// let err = finite_state(vec![0.0, f64::NAN], 3, 0.05).unwrap_err();
/// assert!(err.to_string().contains("after step 3 (t = 0.15 s)"));
/// ```
pub fn finite_state(x: Vec<f64>, step: usize, dt: f64) -> Result<Vec<f64>> {
    if x.iter().all(|v| v.is_finite()) {
        return Ok(x);
    }
    let t = (step as f64 * dt * 1e9).round() / 1e9;
    Err(crate::error::Error::Numerical {
        what: "plant".into(),
        reason: format!(
            "the state is not finite after step {step} (t = {t} s): {x:?}; the plant's parameters or initial state drive it beyond floating-point range"
        ),
    })
}
