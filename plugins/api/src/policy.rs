//! The [`Policy`] trait: a controller `u = π(x, t)`.

use crate::error::Result;

/// A controller mapping the measured state (and the time step) to the applied input.
///
/// Rollouts on the plant call [`Policy::act`]; learning-based policies (the RBF policy
/// of MC-PILCO) add batched evaluation with reverse-mode gradients on top.
#[typetag::serde(tag = "type")]
pub trait Policy: std::fmt::Debug + Send + Sync {
    /// Writes the input for measured state `x` at step `t` into `u`.
    fn act(&self, x: &[f64], t: usize, u: &mut [f64]) -> Result<()>;

    /// A boxed copy.
    fn clone_policy(&self) -> Box<dyn Policy>;
}

impl Clone for Box<dyn Policy> {
    fn clone(&self) -> Self {
        self.clone_policy()
    }
}
