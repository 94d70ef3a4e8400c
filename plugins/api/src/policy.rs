//! The [`Policy`] trait: a controller `u = π(x, t)`, optionally differentiable.

use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::model::Tape;
use crate::spec::SystemSpec;

/// Dropout of a policy's hidden units during optimisation: each unit of each
/// particle is dropped with probability `p` (survivors scaled by `1/(1−p)`), a fresh
/// mask per call.
pub struct Dropout<'a> {
    /// Drop probability.
    pub p: f64,
    /// Where the masks come from.
    pub rng: &'a mut ChaCha8Rng,
}

/// A controller mapping the measured state (and the time step) to the applied input.
///
/// Rollouts on the plant call [`Policy::act`]. Policies that are optimised by
/// gradient (MC-PILCO's RBF policy) also implement the batched forward pass over
/// particles, its reverse mode, and a flat parameter vector; the defaults make a
/// policy that is not differentiable say so.
///
/// Batched arrays are row-major: `x` is `M × nx`, `u` is `M × nu`.
#[typetag::serde(tag = "type")]
pub trait Policy: std::fmt::Debug + Send + Sync {
    /// Writes the input for measured state `x` at step `t` into `u`.
    fn act(&self, x: &[f64], t: usize, u: &mut [f64]) -> Result<()>;

    /// Prepares a freshly configured policy for a system (sizes, initial parameters
    /// drawn from `rng`). Called once before the first use; a no-op by default.
    fn initialize(&mut self, _spec: &SystemSpec, _rng: &mut ChaCha8Rng) -> Result<()> {
        Ok(())
    }

    /// Draws fresh parameters after a failed optimisation (MC-PILCO re-initialises on
    /// NaN costs). By default the same as [`Self::initialize`].
    fn reinitialize(&mut self, spec: &SystemSpec, rng: &mut ChaCha8Rng) -> Result<()> {
        self.initialize(spec, rng)
    }

    /// The trainable parameters as one vector.
    fn parameters(&self) -> Vec<f64> {
        Vec::new()
    }

    /// Replaces the trainable parameters (same length as [`Self::parameters`]).
    fn set_parameters(&mut self, theta: &[f64]) -> Result<()> {
        if theta.is_empty() {
            Ok(())
        } else {
            Err(Error::invalid(
                "set_parameters",
                "this policy has no trainable parameters",
            ))
        }
    }

    /// A tape with buffers for batches of up to `particles` rows.
    fn new_tape(&self, _particles: usize) -> Result<Tape> {
        Err(Error::invalid("policy", "this policy is not differentiable"))
    }

    /// Batched actions at step `t` for the `M` rows of `x`, recorded on `tape` for
    /// [`Self::backward`]; `dropout` (if any) is applied to the hidden units.
    fn act_batch(
        &self,
        _x: &[f64],
        _t: usize,
        _dropout: Option<Dropout<'_>>,
        _tape: &mut Tape,
        _u: &mut [f64],
    ) -> Result<()> {
        Err(Error::invalid("policy", "this policy is not differentiable"))
    }

    /// Reverse mode through the last [`Self::act_batch`] on `tape`: given `∂L/∂u`,
    /// *adds* `∂L/∂x` (`M × nx`) and `∂L/∂θ` (length of [`Self::parameters`]).
    fn backward(&self, _tape: &mut Tape, _d_u: &[f64], _d_x: &mut [f64], _d_theta: &mut [f64]) -> Result<()> {
        Err(Error::invalid("policy", "this policy is not differentiable"))
    }

    /// A boxed copy.
    fn clone_policy(&self) -> Box<dyn Policy>;
}

impl Clone for Box<dyn Policy> {
    fn clone(&self) -> Self {
        self.clone_policy()
    }
}
