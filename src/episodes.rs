//! Episodes of one fixed controller on a plant from sampled initial states — how
//! `ebpilco apply` scores a learned policy and `ebpilco plan --episodes` a plan's
//! feedback law.

use anyhow::{Context, Result, bail};
use ebpilco_api::rollout::{closed_loop, sample_x0, sample_x0_per_state};
use ebpilco_api::{Cost, Plant, Policy, RolloutSettings};

use crate::runner::trial_rng;
use crate::success::SuccessCriterion;

/// What one episode gave.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// The summed report cost (NaN without one).
    pub cost: f64,
    /// Whether the plant's true states met the success criterion.
    pub success: bool,
    /// Per success condition, its largest deviation in the window as a fraction of
    /// its tolerance (see [`SuccessCriterion::worst_in_window`]).
    pub worst: Vec<f64>,
}

/// How episodes are run and scored.
#[derive(Debug, Clone, Copy)]
pub struct Episodes<'a> {
    /// Mean of the initial state.
    pub x_mean: &'a [f64],
    /// Initial-state variance and measurement noise.
    pub settings: &'a RolloutSettings,
    /// Steps per episode.
    pub steps: usize,
    /// Episode `k` draws its initial state and noise from stream `k` of this seed,
    /// like trial `k` of a run.
    pub seed: u64,
    /// When an episode succeeds.
    pub success: &'a SuccessCriterion,
    /// The cost episodes are scored with (none: their cost is NaN).
    pub report_cost: Option<&'a dyn Cost>,
    /// Per-state std of the initial state, in place of `settings.x0_var` (a
    /// robustness study's wider spread; none: the settings').
    pub x0_std: Option<&'a [f64]>,
}

impl Episodes<'_> {
    /// Runs `count` episodes of `policy` on `plant`.
    pub fn run(&self, plant: &mut dyn Plant, policy: &dyn Policy, count: usize) -> Result<Vec<Episode>> {
        let spec = plant.spec();
        let nu = spec.input_dim();
        (0..count)
            .map(|episode| {
                let mut rng = trial_rng(self.seed, episode);
                let x0 = match self.x0_std {
                    Some(std) => sample_x0_per_state(self.x_mean, std, &mut rng)?,
                    None => sample_x0(self.x_mean, &self.settings.x0_var, &mut rng)?,
                };
                let rollout = closed_loop(
                    plant,
                    &x0,
                    self.steps,
                    self.settings.noise_std,
                    &mut rng,
                    |y, t, _| {
                        let mut u = vec![0.0; nu];
                        policy.act(y, t, &mut u)?;
                        Ok(u)
                    },
                )
                .with_context(|| format!("episode {episode}"))?;
                Ok(Episode {
                    cost: self.report_cost.map_or(f64::NAN, |c| rollout.cost_sum(c)),
                    success: self.success.evaluate(&rollout.true_states, spec.dt),
                    worst: self.success.worst_in_window(&rollout.true_states, spec.dt),
                })
            })
            .collect()
    }
}

/// The per-state initial std that `--x0-std` asks for: one value per state, or a
/// single value for the generalised positions (the angles included), the
/// velocities keeping `x0_var`'s std (a plant that names no position–velocity pairs
/// takes the value for every state). Each value must be finite and ≥ 0.
pub fn x0_std_per_state(
    given: &[f64],
    spec: &ebpilco_api::SystemSpec,
    x0_var: &ebpilco_api::rollout::InitialVariance,
) -> Result<Vec<f64>> {
    if let Some(bad) = given.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
        bail!("--x0-std: {bad} is not a finite std ≥ 0");
    }
    let nx = spec.state_dim();
    match given {
        [one] if nx != 1 => {
            if spec.position_velocity.is_empty() {
                return Ok(vec![*one; nx]);
            }
            let mut std = x0_var.stds(nx)?;
            for pv in &spec.position_velocity {
                std[pv.position] = *one;
            }
            Ok(std)
        }
        all if all.len() == nx => Ok(all.to_vec()),
        other => bail!(
            "--x0-std: {} values for the {nx} states {:?}; give one (for the positions and angles) or one per state",
            other.len(),
            spec.state_names
        ),
    }
}
