//! The [`Stage`] trait: one phase of a learning algorithm, and what it sees.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::cost::Cost;
use crate::error::Result;
use crate::metrics::Details;
use crate::model::{DynamicsModel, Transitions};
use crate::observer::Observer;
use crate::plant::Plant;
use crate::policy::Policy;
use crate::rollout::{Rollout, RolloutSettings};
use crate::spec::SystemSpec;
use crate::trajectory::{Plan, TrajectoryOptimizer};

/// State that stages hand to each other across trials (and that a resumed run
/// restores): the last trajectory plan, the learned policy.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Shared {
    /// The last plan a trajectory optimiser made (for policy pretraining).
    pub last_plan: Option<Plan>,
    /// The learned policy, once a stage has one.
    pub policy: Option<Box<dyn Policy>>,
}

/// Which of an experiment's optional tables are present, for [`Stage::check`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tables {
    /// `[model]`.
    pub model: bool,
    /// `[optimizer]`.
    pub optimizer: bool,
    /// `[cost]`.
    pub cost: bool,
    /// `[policy]`.
    pub policy: bool,
    /// Whether `[optimizer]` squashes its inputs ([`crate::TrajectoryOptimizer::squashes`]);
    /// false without `[optimizer]`. A stage that continues that optimiser's raw inputs
    /// (a refinement) must squash the same way.
    pub optimizer_squashes: bool,
}

impl Tables {
    /// The tables of an experiment with these optional ones present (`optimizer_squashes`
    /// derived from the optimiser).
    pub fn of(
        model: bool,
        optimizer: Option<&dyn crate::TrajectoryOptimizer>,
        cost: bool,
        policy: bool,
    ) -> Tables {
        Tables {
            model,
            optimizer: optimizer.is_some(),
            cost,
            policy,
            optimizer_squashes: optimizer.is_some_and(|o| o.squashes()),
        }
    }

    /// Every table present.
    pub const ALL: Tables = Tables {
        model: true,
        optimizer: true,
        cost: true,
        policy: true,
        optimizer_squashes: false,
    };

    /// An error naming `stage` and each of `needed` (`"[model]"`, `"[optimizer]"`,
    /// `"[cost]"`, `"[policy]"`) that is absent, with `why` appended when given.
    ///
    /// ```
    /// use ebpilco_api::stage::Tables;
    /// let tables = Tables { model: true, ..Tables::default() };
    /// assert!(tables.require("Mine", &["[model]"], "").is_ok());
    /// let err = tables.require("Mine", &["[model]", "[policy]"], "").unwrap_err();
    /// assert!(err.to_string().contains("needs [policy]"));
    /// ```
    pub fn require(&self, stage: &str, needed: &[&str], why: &str) -> Result<()> {
        let missing: Vec<&str> = needed
            .iter()
            .copied()
            .filter(|table| match *table {
                "[model]" => !self.model,
                "[optimizer]" => !self.optimizer,
                "[cost]" => !self.cost,
                "[policy]" => !self.policy,
                _ => true,
            })
            .collect();
        if missing.is_empty() {
            return Ok(());
        }
        let why = if why.is_empty() {
            String::new()
        } else {
            format!(" ({why})")
        };
        Err(crate::error::Error::invalid(
            stage,
            format!("needs {} in the config{why}", missing.join(", ")),
        ))
    }
}

/// Everything a stage may use for one trial.
pub struct TrialContext<'a> {
    /// Global trial index (0 for the first trial of the run).
    pub trial: usize,
    /// The plant's spec.
    pub spec: &'a SystemSpec,
    /// The plant ("the real system").
    pub plant: &'a mut dyn Plant,
    /// The dynamics model, if the experiment has one.
    pub model: Option<&'a mut dyn DynamicsModel>,
    /// The trajectory optimiser, if the experiment has one.
    pub optimizer: Option<&'a dyn TrajectoryOptimizer>,
    /// The trajectory-optimisation cost, if the experiment has one.
    pub cost: Option<&'a dyn Cost>,
    /// Every transition observed so far (measured states).
    pub data: &'a Transitions,
    /// How to run rollouts.
    pub rollout: &'a RolloutSettings,
    /// Control steps per trial.
    pub steps: usize,
    /// The trial's random stream (derived from the seed and the trial index, so a
    /// resumed run draws the same numbers).
    pub rng: &'a mut ChaCha8Rng,
    /// Progress reports.
    pub observer: &'a mut dyn Observer,
    /// State handed between stages.
    pub shared: &'a mut Shared,
}

/// What a stage did in one trial.
#[derive(Debug, Clone, Default)]
pub struct TrialOutput {
    /// The rollout on the plant.
    pub rollout: Rollout,
    /// The policy that was applied, to be saved with the trial.
    pub policy: Option<Box<dyn Policy>>,
    /// A model of the stage's own that the trial fitted and used instead of the
    /// experiment's `[model]`: saved as the trial's `model.json` in its place.
    pub model: Option<Box<dyn DynamicsModel>>,
    /// Seconds spent fitting the model.
    pub fit_seconds: f64,
    /// Seconds spent optimising (plans, policies).
    pub optimize_seconds: f64,
    /// Seconds spent on the plant.
    pub rollout_seconds: f64,
    /// Stage-specific numbers for the trial's metrics, written from the stage's typed
    /// metrics ([`Details::of`]; e.g. the exploration noise).
    pub details: Details,
}

/// What a stage without trials of its own did before the next trial (see
/// [`Stage::prepare`]).
#[derive(Debug, Clone, Default)]
pub struct Preparation {
    /// Seconds spent fitting the model.
    pub fit_seconds: f64,
    /// Seconds spent optimising.
    pub optimize_seconds: f64,
    /// Numbers for the next trial's metrics (prefixed by the stage, e.g. `pretrain_rmse`),
    /// written from the stage's typed metrics ([`Details::of`]).
    pub details: Details,
}

/// One phase of an algorithm that interacts with the plant for some trials. An
/// algorithm is a list of stages in the config (`[[stages]] type = "..."`).
///
/// A stage's serialised form is its settings only (what `check` prints and a run
/// folder's `config.toml` holds). What it learns as it runs — plans made so far, a
/// noise decay that falls — lives apart from the settings and crosses a resume
/// through [`Stage::state`] and [`Stage::restore`], saved after every trial.
///
/// A stage with `trials() == 0` works between trials instead (policy pretraining):
/// the runner calls its [`Stage::prepare`] right before the first trial of the next
/// stage that has trials, and books its time and details on that trial — so the
/// trial's wall-clock includes it and a run resumed before that trial repeats it.
///
/// # Example
///
/// A stage that pushes with the largest input for its trials (an exploration that
/// needs no model), run for one trial on a point mass on a rail (as in [`crate::Plant`]'s
/// example):
///
/// ```
/// use ebpilco_api::rollout::{closed_loop, sample_x0};
/// use ebpilco_api::{Error, Result, RolloutSettings, Shared, Stage, Tables, Transitions};
/// use ebpilco_api::{TrialContext, TrialOutput};
/// use rand::SeedableRng;
/// use serde::{Deserialize, Serialize};
/// # use ebpilco_api::spec::{Bounds, PositionVelocity, SystemSpec};
/// # use ebpilco_api::Plant;
/// # #[derive(Debug, Clone, Serialize, Deserialize)]
/// # struct Rail { #[serde(skip)] x: [f64; 2] }
/// # #[typetag::serde]
/// # impl Plant for Rail {
/// #     fn spec(&self) -> SystemSpec {
/// #         SystemSpec { state_names: vec!["p".into(), "p_dot".into()], input_names: vec!["f".into()],
/// #             dt: 0.05, input_bounds: vec![Bounds::symmetric(1.0)], angles: vec![],
/// #             position_velocity: vec![PositionVelocity { position: 0, velocity: 1 }], chain: None }
/// #     }
/// #     fn reset(&mut self, x0: &[f64]) -> Result<()> { self.x = [x0[0], x0[1]]; Ok(()) }
/// #     fn state(&self) -> Vec<f64> { self.x.to_vec() }
/// #     fn step(&mut self, u: &[f64]) -> Result<Vec<f64>> {
/// #         let (a, dt) = (u[0].clamp(-1.0, 1.0), 0.05);
/// #         self.x = [self.x[0] + self.x[1] * dt + 0.5 * a * dt * dt, self.x[1] + a * dt];
/// #         Ok(self.x.to_vec())
/// #     }
/// #     fn clone_plant(&self) -> Box<dyn Plant> { Box::new(self.clone()) }
/// # }
///
/// #[derive(Debug, Clone, Serialize, Deserialize)]
/// #[serde(deny_unknown_fields)]
/// struct FullThrottle {
///     trials: usize,
/// }
///
/// #[ebpilco_api::plugin(summary = "push with the largest input for every trial", example = "type = \"FullThrottle\"\ntrials = 2\n")]
/// impl Stage for FullThrottle {
///     fn trials(&self) -> usize {
///         self.trials
///     }
///     fn check(&self, _tables: Tables) -> Result<()> {
///         match self.trials {
///             0 => Err(Error::invalid("FullThrottle", "trials must be at least 1")),
///             _ => Ok(()),
///         }
///     }
///     fn run_trial(&mut self, ctx: TrialContext<'_>) -> Result<TrialOutput> {
///         let upper: Vec<f64> = ctx.spec.input_bounds.iter().map(|b| b.upper).collect();
///         let mean = ctx.rollout.mean(&ctx.plant.rest_state());
///         let x0 = sample_x0(&mean, &ctx.rollout.x0_var, ctx.rng)?;
///         let noise = ctx.rollout.noise_std;
///         let rollout = closed_loop(ctx.plant, &x0, ctx.steps, noise, ctx.rng, |_, _, _| Ok(upper.clone()))?;
///         Ok(TrialOutput { rollout, ..Default::default() })
///     }
///     fn clone_stage(&self) -> Box<dyn Stage> {
///         Box::new(self.clone())
///     }
/// }
///
/// // A config's `[[stages]]` table builds it; `check` refuses bad settings.
/// let mut stage: Box<dyn Stage> = toml::from_str("type = \"FullThrottle\"\ntrials = 2").unwrap();
/// stage.check(Tables::default()).unwrap();
///
/// let mut plant = Rail { x: [0.0; 2] };
/// let spec = plant.spec();
/// let rollout = RolloutSettings { horizon: 1.0, x0_var: 0.0.into(), ..Default::default() };
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
/// let ctx = TrialContext {
///     trial: 0,
///     spec: &spec,
///     plant: &mut plant,
///     model: None,
///     optimizer: None,
///     cost: None,
///     data: &Transitions::default(),
///     rollout: &rollout,
///     steps: 20,
///     rng: &mut rng,
///     observer: &mut ebpilco_api::observer::Silent,
///     shared: &mut Shared::default(),
/// };
/// let out = stage.run_trial(ctx).unwrap();
/// // Pushed at 1 m/s² for 1 s from rest: 0.5 m and 1 m/s.
/// let last = &out.rollout.true_states[20];
/// assert!((last[0] - 0.5).abs() < 1e-12 && (last[1] - 1.0).abs() < 1e-12, "{last:?}");
///
/// // The conformance kit: deterministic, resumable, rollouts inside the bounds.
/// use ebpilco_api::testing::{StageSetup, check_stage};
/// let setup = StageSetup {
///     plant: &plant,
///     model: None,
///     optimizer: None,
///     cost: None,
///     shared: Shared::default(),
///     data: Transitions::default(),
///     rollout,
///     steps: 20,
/// };
/// assert_eq!(check_stage(stage.as_ref(), &setup, 2).len(), 2);
/// ```
#[typetag::serde(tag = "type")]
pub trait Stage: std::fmt::Debug + Send + Sync {
    /// How many trials the stage runs (0: it only prepares, see [`Stage::prepare`]).
    fn trials(&self) -> usize;

    /// Whether the stage ends after its first trial that meets the experiment's
    /// `[success]` (or its `[hand_over]`, when it has one; false by default). Its unused trials then go to the next stage
    /// with trials, so the run's total stays the sum of the stages' `trials`; the
    /// config is refused when no such stage follows. A pure function of the
    /// settings: a resumed run replays it from the recorded successes.
    fn ends_on_success(&self) -> bool {
        false
    }

    /// Whether the stage learns from the trials before it (it fits the `[model]` on
    /// them), so that, with a model learned from data, some stage before it must run
    /// a trial: the config is refused otherwise. False by default.
    fn learns_from_earlier_trials(&self) -> bool {
        false
    }

    /// The work of a stage without trials, with the context of the trial that follows
    /// it (whose `rollout`, `steps` and `plant` describe the task; the stage must not
    /// interact with the plant). A no-op by default.
    fn prepare(&mut self, _ctx: TrialContext<'_>) -> Result<Preparation> {
        Ok(Preparation::default())
    }

    /// Checks the stage's own tables against the plant's spec and binds what needs
    /// the plant (a cost on a link point). Called when the config is loaded, before
    /// any trial.
    fn bind(&mut self, _spec: &SystemSpec) -> Result<()> {
        Ok(())
    }

    /// Checks, before any work starts, that the experiment has the tables the stage
    /// needs (see [`Tables::require`]) and that the stage's own settings are valid.
    fn check(&self, tables: Tables) -> Result<()>;

    /// Runs one trial.
    fn run_trial(&mut self, ctx: TrialContext<'_>) -> Result<TrialOutput>;

    /// The stage's runtime state after a trial (JSON), for a resumed run; `null` for
    /// a stage without state (the default).
    fn state(&self) -> serde_json::Value {
        serde_json::Value::Null
    }

    /// Continues from what [`Stage::state`] returned after the last finished trial.
    /// Implementations should read the keys they know and ignore the rest (so the
    /// state of an older version's stage, saved with its settings, still restores).
    /// A no-op by default.
    fn restore(&mut self, _state: serde_json::Value) -> Result<()> {
        Ok(())
    }

    /// A boxed copy, internal state included.
    fn clone_stage(&self) -> Box<dyn Stage>;
}

impl Clone for Box<dyn Stage> {
    fn clone(&self) -> Self {
        self.clone_stage()
    }
}
