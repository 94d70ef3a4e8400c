//! GP-iLQR exploration: the paper's Algorithm 1.

use std::time::Instant;

use ebpilco_api::rollout::{closed_loop, sample_x0};
use ebpilco_api::{
    Bounds, Details, Error, Policy, Result, Stage, Tables, TrialContext, TrialMetrics, TrialOutput,
};
use ebpilco_policies::TimeVaryingLinear;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Each trial: fit the model on all data; plan with iLQR on it from the initial-state
/// mean (the first plan from random controls, later ones from zero controls, as the
/// paper, or from the last plan with `warm_start`); roll the plan out on the plant
/// with feedback compensation `g = v*_t + K_t(x̂ − x*_t)`, `ŝ = s(g)`, and
/// variance-adaptive noise: with `σ²_tot` the model's total predicted variance at
/// `(x̂, ŝ)`,
/// `σ² = σ²_tot + exp(−a (σ²_tot − b))`, `ũ_i ~ N(ŝ_i, (f h_i)² σ²)` clipped to the
/// bounds less `clip_margin`, where `h_i` is input `i`'s half-range
/// `(upper − lower)/2` and `f` is `noise_fraction`. The noise is thus stated relative
/// to each input's range: the same settings explore a ±10 N cart-pole and a
/// ±3.5 N·m pendubot alike (for the cart-pole, `f = 0.1` is a std of `σ` N).
///
/// The decay `a` is lowered (× `decay_factor`) after a trial whose mean `σ²_tot` fell
/// below the previous trial's, so exploration shrinks as the model grows confident.
/// The paper gives no values for `a` and `b`; with the defaults (a = 1, b = 1,
/// f = 0.1) the noise std starts near `σ = √e ≈ 1.6` (16 % of the half-range, when
/// the model is confident) and grows with the model's variance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IlqrExploration {
    /// Number of trials.
    pub trials: usize,
    /// Noise decay `a` of the first trial (it falls as the stage runs, see
    /// [`ExplorationState::decay`]).
    pub decay: f64,
    /// Variance offset `b`.
    pub offset: f64,
    /// Noise std per unit of `σ`, as a fraction `f` of each input's half-range.
    pub noise_fraction: f64,
    /// Factor applied to `a` when the model's variance falls.
    pub decay_factor: f64,
    /// Inject the variance-adaptive noise (false: feedback compensation only).
    pub noise: bool,
    /// Distance kept from each input bound when clipping the noisy input.
    pub clip_margin: f64,
    /// Start the first plan from random controls (later plans start from zero, or
    /// from the last plan with `warm_start`).
    pub random_first: bool,
    /// Start each plan after the first from the last plan made (its raw inputs,
    /// zero-padded or cut to this plan's length) instead of zero controls. The paper
    /// starts from zero; where iLQR finds a swing-up only from a good start, a plan
    /// that swung up on the previous model is the better one. False (default; left
    /// out of a written config, so configs written before it existed still resume).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub warm_start: bool,
    /// Further plans per trial, each started from random controls (uniform in the
    /// input bounds, as the first plan), beside the plan from the usual start; the
    /// trial follows the plan with the lowest cost on the model. iLQR is a local
    /// method: on a swing-up with several local minima (the double cart-pole's
    /// "stay hanging" plan) a random start can reach a basin the zero start does not.
    /// Each restart costs one more plan. 0 (default, the paper; left out of a written
    /// config, so configs written before it existed still resume).
    #[serde(skip_serializing_if = "is_zero")]
    pub restarts: usize,
    /// Seconds the plan extends beyond the trial. A finite-horizon plan stops
    /// stabilising in its last steps (its gains there see only the weak terminal
    /// cost); planning past the trial's end keeps a stabilising feedback law for the
    /// whole trial. The paper does not say how it handles the horizon end.
    pub plan_margin: f64,
    /// End the stage at its first trial that meets `[success]` (or the config's
    /// `[hand_over]`, when it has one), handing its unused trials to the next stage:
    /// explore until the planner's controller works on the plant, then pretrain on it
    /// (`trials` is then the most the stage runs).
    pub until_success: bool,
    /// What the stage has learned so far (not a setting: never read from or written
    /// to a config; crosses a resume through [`Stage::state`]).
    #[serde(skip)]
    pub progress: ExplorationState,
}

/// The runtime state of [`IlqrExploration`], apart from its settings.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ExplorationState {
    /// Plans made so far (the first one starts from random controls).
    pub plans_made: usize,
    /// Mean total model variance of the previous trial.
    pub last_mean_variance: Option<f64>,
    /// The current noise decay `a` (`None`: the configured one, before any decrease).
    pub decay: Option<f64>,
}

impl Default for IlqrExploration {
    fn default() -> Self {
        IlqrExploration {
            trials: 5,
            decay: 1.0,
            offset: 1.0,
            noise_fraction: 0.1,
            decay_factor: 0.5,
            noise: true,
            clip_margin: 1e-3,
            random_first: true,
            warm_start: false,
            restarts: 0,
            plan_margin: 0.5,
            until_success: false,
            progress: ExplorationState::default(),
        }
    }
}

/// One [`IlqrExploration`] trial, as stored in its `metrics.json`.
#[derive(Debug, Clone, PartialEq)]
pub struct IlqrTrialMetrics {
    /// The plan's cost on the model.
    pub plan_cost: f64,
    /// iLQR iterations of the plan.
    pub plan_iterations: usize,
    /// The mean over the trial's steps of the model's total predictive variance `σ²_tot`.
    pub mean_model_variance: f64,
    /// The mean over the trial's steps of the exploration noise std (input units).
    pub mean_noise_std: f64,
    /// The noise decay `a` the trial used.
    pub noise_decay: f64,
    /// With `restarts`: which start gave the plan followed (0: the usual start,
    /// `k`: the k-th random restart).
    pub plan_start: Option<usize>,
}

impl TrialMetrics for IlqrTrialMetrics {
    fn entries(&self) -> Vec<(&'static str, Option<f64>)> {
        vec![
            ("plan_cost", Some(self.plan_cost)),
            ("plan_iterations", Some(self.plan_iterations as f64)),
            ("mean_model_variance", Some(self.mean_model_variance)),
            ("mean_noise_std", Some(self.mean_noise_std)),
            ("noise_decay", Some(self.noise_decay)),
            ("plan_start", self.plan_start.map(|k| k as f64)),
        ]
    }

    fn from_details(d: &Details) -> Option<Self> {
        Some(IlqrTrialMetrics {
            plan_cost: d.get("plan_cost")?,
            plan_iterations: d.get("plan_iterations")? as usize,
            mean_model_variance: d.get("mean_model_variance")?,
            mean_noise_std: d.get("mean_noise_std")?,
            noise_decay: d.get("noise_decay")?,
            plan_start: d.get("plan_start").map(|k| k as usize),
        })
    }
}

#[ebpilco_api::plugin(
    summary = "GP-iLQR (paper, Algorithm 1): fit, plan with iLQR on the model, roll out with feedback and variance-adaptive noise",
    example = "type = \"IlqrExploration\"\ntrials = 5\ndecay = 1.0\noffset = 1.0\nnoise_fraction = 0.1\ndecay_factor = 0.5\n"
)]
impl Stage for IlqrExploration {
    fn trials(&self) -> usize {
        self.trials
    }

    fn learns_from_earlier_trials(&self) -> bool {
        true
    }

    fn ends_on_success(&self) -> bool {
        self.until_success
    }

    fn check(&self, tables: Tables) -> Result<()> {
        tables.require("IlqrExploration", &["[model]", "[optimizer]", "[cost]"], "")?;
        let non_negative = |v: f64| v >= 0.0 && v.is_finite();
        ebpilco_api::error::first_broken_rule(
            "IlqrExploration",
            &[
                ("trials", self.trials > 0, "≥ 1", self.trials.to_string()),
                (
                    "decay",
                    non_negative(self.decay),
                    "a finite number ≥ 0",
                    self.decay.to_string(),
                ),
                (
                    "offset",
                    self.offset.is_finite(),
                    "a finite number",
                    self.offset.to_string(),
                ),
                (
                    "noise_fraction",
                    non_negative(self.noise_fraction),
                    "a finite number ≥ 0",
                    self.noise_fraction.to_string(),
                ),
                (
                    "decay_factor",
                    self.decay_factor > 0.0 && self.decay_factor <= 1.0,
                    "in (0, 1]",
                    self.decay_factor.to_string(),
                ),
                (
                    "clip_margin",
                    non_negative(self.clip_margin),
                    "a finite number ≥ 0",
                    self.clip_margin.to_string(),
                ),
                (
                    "plan_margin",
                    non_negative(self.plan_margin),
                    "a finite number ≥ 0",
                    self.plan_margin.to_string(),
                ),
            ],
        )
    }

    fn run_trial(&mut self, ctx: TrialContext<'_>) -> Result<TrialOutput> {
        let missing = || Error::invalid("IlqrExploration", "needs [model], [optimizer] and [cost]");
        let model = ctx.model.ok_or_else(missing)?;
        let (optimizer, cost) = (ctx.optimizer.ok_or_else(missing)?, ctx.cost.ok_or_else(missing)?);
        let spec = ctx.spec;
        let bounds = &spec.input_bounds;

        let start = Instant::now();
        model.fit(spec, ctx.data, ctx.observer)?;
        let fit_seconds = start.elapsed().as_secs_f64();

        let start = Instant::now();
        let x_mean = ctx.rollout.mean(&ctx.plant.rest_state());
        let plan_steps = ctx.steps + (self.plan_margin / spec.dt).round() as usize;
        let initial: Option<Vec<Vec<f64>>> = if self.progress.plans_made == 0 {
            self.random_first
                .then(|| random_controls(ctx.rng, plan_steps, bounds))
        } else if self.warm_start {
            ctx.shared
                .last_plan
                .as_ref()
                .map(|last| last.warm_start(plan_steps, bounds.len()))
        } else {
            None
        };
        let mut plan = optimizer.optimize(
            &*model,
            cost,
            &x_mean,
            plan_steps,
            initial.as_deref(),
            ctx.observer,
        )?;
        let mut plan_start = (self.restarts > 0).then_some(0);
        for restart in 1..=self.restarts {
            let controls = random_controls(ctx.rng, plan_steps, bounds);
            let candidate =
                optimizer.optimize(&*model, cost, &x_mean, plan_steps, Some(&controls), ctx.observer)?;
            // Strictly lower: a tie keeps the earlier start.
            if candidate.cost() < plan.cost() {
                plan = candidate;
                plan_start = Some(restart);
            }
        }
        let optimize_seconds = start.elapsed().as_secs_f64();
        let policy = TimeVaryingLinear::from_plan(&plan, bounds, optimizer.squashes())?;

        let start = Instant::now();
        let (nx, nu) = (spec.state_dim(), spec.input_dim());
        let mut tape = model.new_tape(1)?;
        let (mut mean, mut var) = (vec![0.0; nx], vec![0.0; nx]);
        let (mut variance_sum, mut noise_std_sum) = (0.0, 0.0);
        let decay = self.progress.decay.unwrap_or(self.decay);
        let (offset, noise, margin) = (self.offset, self.noise, self.clip_margin);
        let scales: Vec<f64> = bounds
            .iter()
            .map(|b| self.noise_fraction * (0.5 * (b.upper - b.lower)))
            .collect();
        let x0 = sample_x0(&x_mean, &ctx.rollout.x0_var, ctx.rng)?;
        let rollout = closed_loop(
            ctx.plant,
            &x0,
            ctx.steps,
            ctx.rollout.noise_std,
            ctx.rng,
            |y, t, rng| {
                let mut g = vec![0.0; nu];
                policy.raw(y, t, &mut g)?;
                let s: Vec<f64> = g
                    .iter()
                    .zip(bounds)
                    .map(|(v, b)| optimizer.squash(*v, b.lower, b.upper))
                    .collect();
                model.predict(y, &s, &mut tape, &mut mean, &mut var)?;
                let total: f64 = var.iter().sum();
                let sigma2 = total + (-decay * (total - offset)).exp();
                variance_sum += total;
                noise_std_sum += scales[0] * sigma2.sqrt();
                Ok(s.iter()
                    .zip(bounds)
                    .zip(&scales)
                    .map(|((si, b), scale)| {
                        let eps: f64 = StandardNormal.sample(rng);
                        let u = if noise {
                            si + scale * sigma2.sqrt() * eps
                        } else {
                            *si
                        };
                        u.clamp(b.lower + margin, b.upper - margin)
                    })
                    .collect())
            },
        )?;
        let rollout_seconds = start.elapsed().as_secs_f64();

        let mean_variance = variance_sum / ctx.steps as f64;
        let metrics = IlqrTrialMetrics {
            plan_cost: plan.cost(),
            plan_iterations: plan.iterations(),
            mean_model_variance: mean_variance,
            mean_noise_std: noise_std_sum / ctx.steps as f64,
            noise_decay: decay,
            plan_start,
        };
        let progress = &mut self.progress;
        if progress
            .last_mean_variance
            .is_some_and(|prev| mean_variance < prev)
        {
            progress.decay = Some(decay * self.decay_factor);
        }
        progress.last_mean_variance = Some(mean_variance);
        progress.plans_made += 1;
        ctx.shared.last_plan = Some(plan);
        let policy: Box<dyn Policy> = Box::new(policy);
        Ok(TrialOutput {
            rollout,
            policy: Some(policy),
            fit_seconds,
            optimize_seconds,
            rollout_seconds,
            details: Details::of(&metrics),
            ..Default::default()
        })
    }

    fn state(&self) -> serde_json::Value {
        serde_json::to_value(&self.progress).unwrap_or_default()
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<()> {
        self.progress = serde_json::from_value(state)
            .map_err(|e| Error::invalid("IlqrExploration state", e.to_string()))?;
        Ok(())
    }

    fn clone_stage(&self) -> Box<dyn Stage> {
        Box::new(self.clone())
    }
}

/// For `skip_serializing_if`: a count left at its default.
fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// Raw controls drawn uniformly within each input's bounds, one row per step: the
/// start of the first plan and of each restart.
fn random_controls(rng: &mut impl rand::RngExt, steps: usize, bounds: &[Bounds]) -> Vec<Vec<f64>> {
    (0..steps).map(|_| Bounds::uniform_input(bounds, rng)).collect()
}
