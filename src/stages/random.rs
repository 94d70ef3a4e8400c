//! Random exploration: the MC-PILCO reference's first interaction.

use std::time::Instant;

use ebpilco_api::rollout::{closed_loop, sample_x0};
use ebpilco_api::{Bounds, Error, Result, Stage, Tables, TrialContext, TrialOutput};
use serde::{Deserialize, Serialize};

/// Rollouts with inputs drawn uniformly within the bounds, independently at every
/// step (the reference's `Random_exploration`; it does not squash).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomExploration {
    /// Number of trials.
    pub trials: usize,
}

impl Default for RandomExploration {
    fn default() -> Self {
        RandomExploration { trials: 1 }
    }
}

#[ebpilco_api::plugin(
    summary = "rollouts with inputs uniform in the bounds (MC-PILCO's initial exploration)",
    example = "type = \"RandomExploration\"\ntrials = 1\n"
)]
impl Stage for RandomExploration {
    fn trials(&self) -> usize {
        self.trials
    }

    fn check(&self, _tables: Tables) -> Result<()> {
        if self.trials == 0 {
            return Err(Error::invalid("trials", "must be at least 1"));
        }
        Ok(())
    }

    fn run_trial(&mut self, ctx: TrialContext<'_>) -> Result<TrialOutput> {
        let start = Instant::now();
        let bounds = ctx.spec.input_bounds.clone();
        let x0 = sample_x0(
            &ctx.rollout.mean(&ctx.plant.rest_state()),
            &ctx.rollout.x0_var,
            ctx.rng,
        )?;
        let rollout = closed_loop(
            ctx.plant,
            &x0,
            ctx.steps,
            ctx.rollout.noise_std,
            ctx.rng,
            |_, _, rng| Ok(Bounds::uniform_input(&bounds, rng)),
        )?;
        Ok(TrialOutput {
            rollout,
            rollout_seconds: start.elapsed().as_secs_f64(),
            ..Default::default()
        })
    }

    fn clone_stage(&self) -> Box<dyn Stage> {
        Box::new(self.clone())
    }
}
