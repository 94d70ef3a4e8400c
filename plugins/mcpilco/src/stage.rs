//! The MC-PILCO stage.

use std::time::Instant;

use ebpilco_api::rollout::{closed_loop, sample_x0};
use ebpilco_api::{
    Cost, Details, DynamicsModel, Error, Result, Stage, SystemSpec, Tables, TrialContext, TrialOutput,
};
use serde::{Deserialize, Serialize};

use crate::metrics::McPilcoTrialMetrics;
use crate::optimizer::{McPilco, Task, is_zero};

/// Each trial: fit the model on all data, optimise the experiment's policy by
/// MC-PILCO on it (the first trial of the stage with `first_steps`, later ones with
/// `steps`), roll the policy out on the plant without dropout.
///
/// The model is the experiment's `[model]` unless the stage has its own
/// (`[stages.model]`, any model type). A particle step through a GP costs
/// O(particles · N² · steps) in its N kept points (the predictive variance), while an
/// iLQR plan evaluates the mean at O(N) per state: a stage model with a stricter subset
/// of data keeps MC-PILCO affordable on a large data set while the planning stages use
/// every point.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct McPilcoTrials {
    /// Number of trials.
    #[serde(default = "default_trials")]
    pub trials: usize,
    /// The policy optimiser's settings.
    #[serde(default)]
    pub optimizer: McPilco,
    /// The cost the policy minimises (required: MC-PILCO's saturating cost on the
    /// plant's own states, or a tip cost).
    pub cost: Box<dyn Cost>,
    /// Seconds the particles are simulated beyond the trial's horizon (0: the
    /// trial's horizon, as the reference). A policy that reaches the goal but does
    /// not hold it — an upright balance that is slowly unstable — costs little
    /// within the horizon; simulated past it, the particles that fall pay for it.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub particle_margin: f64,
    /// The model this stage fits and optimises on instead of the experiment's
    /// `[model]` (absent: `[model]`). Fitted on all data each trial; the trial's
    /// `model.json` is this model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<Box<dyn DynamicsModel>>,
    /// Trials done so far: runtime state, not a setting (never read from or written
    /// to a config; crosses a resume through [`Stage::state`]).
    #[serde(skip)]
    pub done: usize,
}

/// The runtime state of [`McPilcoTrials`] saved for a resume: the trials done, and
/// the stage's own model as last fitted (a model that warm-starts its next fit from
/// the last one needs it to continue as if never interrupted).
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(default)]
struct TrialsDone {
    done: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    model: Option<Box<dyn DynamicsModel>>,
}

fn default_trials() -> usize {
    5
}

#[ebpilco_api::plugin(
    summary = "MC-PILCO: fit the model, optimise the policy on particle rollouts, apply it on the plant",
    example = "type = \"McPilcoTrials\"\ntrials = 5\n\n[stages.optimizer]\nparticles = 400\nlr = 0.01\nfirst_steps = 2000\nsteps = 4000\n\n[stages.cost]\ntype = \"SaturatingCost\"\nentries = [2, 0]\ntarget = [3.141592653589793, 0.0]\nlengthscales = [3.0, 1.0]\nabsolute = [true, false]\n"
)]
impl Stage for McPilcoTrials {
    fn trials(&self) -> usize {
        self.trials
    }

    fn learns_from_earlier_trials(&self) -> bool {
        true
    }

    fn bind(&mut self, spec: &SystemSpec) -> Result<()> {
        self.cost
            .bind(spec)
            .map_err(|e| Error::invalid("McPilcoTrials [stages.cost]", e.to_string()))?;
        if let Some(model) = &self.model {
            model
                .check(spec)
                .map_err(|e| Error::invalid("McPilcoTrials [stages.model]", e.to_string()))?;
        }
        // The particles alone, over the shortest rollout: refused here, before any trial,
        // when even that exceeds the machine (the full estimate is checked per trial).
        let (nx, nu) = (spec.state_dim(), spec.input_dim());
        let p = self.optimizer.particles as f64;
        ebpilco_api::memory::check_fits(
            "McPilco.particles",
            &format!("a rollout of {} particles", self.optimizer.particles),
            2.0 * p * (4 * nx + nu + 1) as f64 * 8.0,
            ebpilco_api::memory::total_bytes(),
            "use fewer particles",
        )
    }

    fn check(&self, tables: Tables) -> Result<()> {
        let needed: &[&str] = match self.model {
            Some(_) => &["[policy]"],
            None => &["[model]", "[policy]"],
        };
        tables.require("McPilcoTrials", needed, "")?;
        if self.trials == 0 {
            return Err(Error::invalid("McPilcoTrials", "trials must be at least 1"));
        }
        if !(self.particle_margin.is_finite() && self.particle_margin >= 0.0) {
            return Err(Error::invalid(
                "McPilcoTrials.particle_margin",
                format!("must be a finite number ≥ 0 (s), got {}", self.particle_margin),
            ));
        }
        self.optimizer.check()
    }

    fn run_trial(&mut self, ctx: TrialContext<'_>) -> Result<TrialOutput> {
        self.bind(ctx.spec)?;
        let policy = ctx
            .shared
            .policy
            .as_mut()
            .ok_or_else(|| Error::invalid("McPilcoTrials", "needs [policy] in the config"))?;
        let model: &mut dyn DynamicsModel = match self.model.as_deref_mut() {
            Some(own) => own,
            None => ctx
                .model
                .ok_or_else(|| Error::invalid("McPilcoTrials", "needs [model] or [stages.model]"))?,
        };

        let start = Instant::now();
        model.fit(ctx.spec, ctx.data, ctx.observer)?;
        let fit_seconds = start.elapsed().as_secs_f64();

        let start = Instant::now();
        let x_mean = ctx.rollout.mean(&ctx.plant.rest_state());
        let particle_steps = ctx.steps + (self.particle_margin / ctx.spec.dt).round() as usize;
        let x0_std = ctx.rollout.x0_var.stds(x_mean.len())?;
        let task = Task {
            model: &*model,
            cost: self.cost.as_ref(),
            spec: ctx.spec,
            x0_mean: &x_mean,
            x0_std: &x0_std,
            steps: particle_steps,
        };
        let report =
            self.optimizer
                .optimize(policy.as_mut(), &task, self.done == 0, ctx.rng, ctx.observer)?;
        let optimize_seconds = start.elapsed().as_secs_f64();

        let start = Instant::now();
        let nu = ctx.spec.input_dim();
        let x0 = sample_x0(&x_mean, &ctx.rollout.x0_var, ctx.rng)?;
        let applied = policy.clone();
        let rollout = closed_loop(
            ctx.plant,
            &x0,
            ctx.steps,
            ctx.rollout.noise_std,
            ctx.rng,
            |y, t, _| {
                let mut u = vec![0.0; nu];
                applied.act(y, t, &mut u)?;
                Ok(u)
            },
        )?;
        self.done += 1;
        let (last_j, last_std) = report.costs.last().copied().unwrap_or((f64::NAN, f64::NAN));
        let first_j = report.costs.first().map_or(f64::NAN, |c| c.0);
        let metrics = McPilcoTrialMetrics {
            optimization_steps: report.steps,
            initial_particle_cost: first_j,
            final_particle_cost: last_j,
            final_particle_cost_std: last_std,
            reinitializations: report.reinitializations,
            reverted_to: report.reverted_to_step.map(|k| (k, report.costs[k].0)),
            particle_steps: (particle_steps != ctx.steps).then_some(particle_steps),
            backtracks: report.backtracks,
            acceptance: report.acceptance,
        };
        Ok(TrialOutput {
            rollout,
            policy: Some(applied),
            model: self.model.as_ref().map(|m| m.clone_model()),
            fit_seconds,
            optimize_seconds,
            rollout_seconds: start.elapsed().as_secs_f64(),
            details: Details::of(&metrics),
        })
    }

    fn state(&self) -> serde_json::Value {
        let state = TrialsDone {
            done: self.done,
            model: self.model.as_ref().map(|m| m.clone_model()),
        };
        serde_json::to_value(state).unwrap_or_default()
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<()> {
        let TrialsDone { done, model } = serde_json::from_value(state)
            .map_err(|e| Error::invalid("McPilcoTrials state", e.to_string()))?;
        self.done = done;
        // The fitted model replaces the unfitted one of the settings (a state saved
        // before the stage had a model of its own, or without one, has none).
        if self.model.is_some()
            && let Some(fitted) = model
        {
            self.model = Some(fitted);
        }
        Ok(())
    }

    fn clone_stage(&self) -> Box<dyn Stage> {
        Box::new(self.clone())
    }
}
