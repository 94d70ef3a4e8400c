//! [`SystemSpec`]: what a plant tells the rest of the toolkit about itself.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, check_vector};
use crate::kinematics::PlanarChain;

/// Closed interval `[lower, upper]` for one input.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Smallest admissible value.
    pub lower: f64,
    /// Largest admissible value.
    pub upper: f64,
}

impl Bounds {
    /// One input drawn uniformly within each of `bounds` (the random-exploration
    /// input, and a random start for a trajectory optimiser).
    ///
    /// ```
    /// use ebpilco_api::Bounds;
    /// use rand::SeedableRng;
    /// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    /// let u = Bounds::uniform_input(&[Bounds::symmetric(10.0)], &mut rng);
    /// assert!(u.len() == 1 && u[0].abs() < 10.0);
    /// ```
    pub fn uniform_input(bounds: &[Bounds], rng: &mut impl rand::RngExt) -> Vec<f64> {
        bounds
            .iter()
            .map(|b| rng.random_range(b.lower..b.upper))
            .collect()
    }

    /// The symmetric interval `[-max, max]`.
    pub fn symmetric(max: f64) -> Self {
        Bounds {
            lower: -max,
            upper: max,
        }
    }

    /// `value` clamped into the interval.
    pub fn clamp(&self, value: f64) -> f64 {
        value.clamp(self.lower, self.upper)
    }

    /// An error naming `what` unless `lower < upper`, both finite.
    pub fn check(&self, what: &str) -> Result<()> {
        if self.lower.is_finite() && self.upper.is_finite() && self.lower < self.upper {
            return Ok(());
        }
        Err(Error::invalid(
            what,
            format!("need finite lower < upper, got [{}, {}]", self.lower, self.upper),
        ))
    }
}

/// A generalised position and the state entry that is its time derivative.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositionVelocity {
    /// Index of the position in the state vector.
    pub position: usize,
    /// Index of its velocity in the state vector.
    pub velocity: usize,
}

/// Static description of a controlled system: names, sample time, input bounds and
/// the structure learners need (which entries are angles, which positions pair with
/// which velocities).
///
/// GP models build their input features from it (angles as `sin`/`cos`), the
/// speed-integration model integrates positions from the velocity pairs, and every
/// CSV the CLI writes uses the names as its header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemSpec {
    /// Names of the state entries, in state-vector order.
    pub state_names: Vec<String>,
    /// Names of the inputs, in input-vector order.
    pub input_names: Vec<String>,
    /// Sample time in seconds: one `Plant::step` holds the input for `dt`.
    pub dt: f64,
    /// Admissible range of each input; plants saturate inputs outside it.
    pub input_bounds: Vec<Bounds>,
    /// Indices of state entries that are angles (unwrapped, in radians).
    pub angles: Vec<usize>,
    /// Position/velocity pairs of a mechanical system. Empty for systems without
    /// that structure.
    pub position_velocity: Vec<PositionVelocity>,
    /// The robot's kinematic tree, for plants that are planar mechanisms: where its
    /// links are at a state. Generic costs and success conditions that refer to a
    /// link (a tip distance, an absolute link angle) need it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chain: Option<PlanarChain>,
}

impl SystemSpec {
    /// Number of state entries.
    pub fn state_dim(&self) -> usize {
        self.state_names.len()
    }

    /// Number of inputs.
    pub fn input_dim(&self) -> usize {
        self.input_names.len()
    }

    /// Whether state entry `i` is an angle.
    pub fn is_angle(&self, i: usize) -> bool {
        self.angles.contains(&i)
    }

    /// Index of the state entry called `name`.
    pub fn state_index(&self, name: &str) -> Option<usize> {
        self.state_names.iter().position(|n| n == name)
    }

    /// The kinematic chain, or an error saying that `what` needs one.
    pub fn require_chain(&self, what: &str) -> Result<&PlanarChain> {
        self.chain.as_ref().ok_or_else(|| {
            Error::invalid(
                what,
                "refers to a link, but the plant describes no kinematic chain (UrdfPlant \
                 and CartPoleOde do)",
            )
        })
    }

    /// Checks the spec for internal consistency: unique non-empty names, `dt > 0`,
    /// one finite non-empty interval per input, and in-range, non-overlapping indices.
    pub fn check(&self) -> Result<()> {
        let n = self.state_dim();
        if n == 0 {
            return Err(Error::invalid("system spec", "the state has no entries"));
        }
        for (kind, names) in [("state", &self.state_names), ("input", &self.input_names)] {
            for (i, name) in names.iter().enumerate() {
                if name.trim().is_empty() || name.contains(',') {
                    return Err(Error::invalid(
                        format!("{kind} name #{i}"),
                        format!("{name:?} must be non-empty and contain no comma"),
                    ));
                }
                if names[..i].contains(name) {
                    return Err(Error::invalid(
                        format!("{kind} name #{i}"),
                        format!("{name:?} appears twice"),
                    ));
                }
            }
        }
        if let Some(name) = self.input_names.iter().find(|u| self.state_names.contains(u)) {
            return Err(Error::invalid(
                "system spec",
                format!("{name:?} is both a state and an input name"),
            ));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(Error::invalid(
                "dt",
                format!("must be a positive number of seconds, got {}", self.dt),
            ));
        }
        if self.input_bounds.len() != self.input_dim() {
            return Err(Error::Dimension {
                what: "input_bounds".into(),
                expected: self.input_dim(),
                got: self.input_bounds.len(),
            });
        }
        for (name, b) in self.input_names.iter().zip(&self.input_bounds) {
            b.check(&format!("bounds of input {name:?}"))?;
        }
        let mut used = vec![false; n];
        for &a in &self.angles {
            if a >= n {
                return Err(Error::invalid(
                    "angles",
                    format!("index {a} is out of range for {n} states"),
                ));
            }
        }
        for pv in &self.position_velocity {
            for i in [pv.position, pv.velocity] {
                if i >= n {
                    return Err(Error::invalid(
                        "position_velocity",
                        format!("index {i} is out of range for {n} states"),
                    ));
                }
                if used[i] {
                    return Err(Error::invalid(
                        "position_velocity",
                        format!("state {:?} appears in two pairs", self.state_names[i]),
                    ));
                }
                used[i] = true;
            }
            if self.is_angle(pv.velocity) {
                return Err(Error::invalid(
                    "position_velocity",
                    format!(
                        "velocity {:?} is marked as an angle",
                        self.state_names[pv.velocity]
                    ),
                ));
            }
        }
        if let Some(chain) = &self.chain {
            chain.check(n)?;
        }
        Ok(())
    }

    /// Validates an input vector (length, finiteness) and writes it, saturated into
    /// [`Self::input_bounds`], to `out`. `what` names the caller in errors.
    pub fn saturate_input(&self, what: &str, u: &[f64], out: &mut [f64]) -> Result<()> {
        check_vector(what, u, self.input_dim())?;
        for ((o, &v), b) in out.iter_mut().zip(u).zip(&self.input_bounds) {
            *o = b.clamp(v);
        }
        Ok(())
    }

    /// Validates a state vector (length, finiteness). `what` names the caller in errors.
    pub fn check_state(&self, what: &str, x: &[f64]) -> Result<()> {
        check_vector(what, x, self.state_dim())
    }
}
