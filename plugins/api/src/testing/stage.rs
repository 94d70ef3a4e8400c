//! [`check_stage`].

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::cost::Cost;
use crate::model::{DynamicsModel, Transitions};
use crate::observer::Silent;
use crate::plant::Plant;
use crate::rollout::{Rollout, RolloutSettings};
use crate::stage::{Shared, Stage, Tables, TrialContext, TrialOutput};
use crate::trajectory::TrajectoryOptimizer;

/// What [`check_stage`] runs a stage on: the plant and the experiment's optional
/// tables, and what earlier stages left, as a run hands them to the stage.
pub struct StageSetup<'a> {
    /// The plant (a copy for each run of the check).
    pub plant: &'a dyn Plant,
    /// `[model]`, if the experiment has one (a copy for each run).
    pub model: Option<&'a dyn DynamicsModel>,
    /// `[optimizer]`, if the experiment has one.
    pub optimizer: Option<&'a dyn TrajectoryOptimizer>,
    /// `[cost]`, if the experiment has one.
    pub cost: Option<&'a dyn Cost>,
    /// What earlier stages handed over: the `[policy]` (present when the experiment
    /// has one), the last plan.
    pub shared: Shared,
    /// Transitions of earlier trials.
    pub data: Transitions,
    /// The rollout settings (horizon, noise, initial-state spread).
    pub rollout: RolloutSettings,
    /// Steps per trial.
    pub steps: usize,
}

/// One run of the stage over the check's trials: what the run hands between trials.
struct Run {
    stage: Box<dyn Stage>,
    plant: Box<dyn Plant>,
    model: Option<Box<dyn DynamicsModel>>,
    shared: Shared,
    data: Transitions,
}

impl Run {
    fn new(stage: Box<dyn Stage>, setup: &StageSetup) -> Run {
        Run {
            stage,
            plant: setup.plant.clone_plant(),
            model: setup.model.map(|m| m.clone_model()),
            shared: setup.shared.clone(),
            data: setup.data.clone(),
        }
    }

    /// The context of trial `trial`, with that trial's random stream in `rng`.
    fn context<'a>(
        &'a mut self,
        setup: &'a StageSetup,
        spec: &'a crate::SystemSpec,
        trial: usize,
        rng: &'a mut ChaCha8Rng,
        observer: &'a mut Silent,
    ) -> (&'a mut Box<dyn Stage>, TrialContext<'a>) {
        let ctx = TrialContext {
            trial,
            spec,
            plant: &mut *self.plant,
            model: self.model.as_mut().map(|m| &mut **m as &mut dyn DynamicsModel),
            optimizer: setup.optimizer,
            cost: setup.cost,
            data: &self.data,
            rollout: &setup.rollout,
            steps: setup.steps,
            rng,
            observer,
            shared: &mut self.shared,
        };
        (&mut self.stage, ctx)
    }

    fn trial(&mut self, setup: &StageSetup, spec: &crate::SystemSpec, trial: usize) -> TrialOutput {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + trial as u64);
        let mut observer = Silent;
        let (stage, ctx) = self.context(setup, spec, trial, &mut rng, &mut observer);
        let out = stage
            .run_trial(ctx)
            .unwrap_or_else(|e| panic!("{:?}: trial {trial} failed: {e}", self.stage));
        self.data
            .push_trajectory(&out.rollout.measured, &out.rollout.inputs);
        out
    }
}

/// What a run holds after a trial: the stage's saved state, the model, the handed-over
/// state and the transitions so far.
type Handover = (
    serde_json::Value,
    Option<Box<dyn DynamicsModel>>,
    Shared,
    Transitions,
);

/// A fresh copy of `stage` through its JSON form (its plugin registration), bound to
/// the plant.
fn round_trip(stage: &dyn Stage, spec: &crate::SystemSpec) -> Box<dyn Stage> {
    let json = serde_json::to_value(stage).unwrap_or_else(|e| panic!("{stage:?} does not serialise: {e}"));
    let mut copy: Box<dyn Stage> = serde_json::from_value(json.clone())
        .unwrap_or_else(|e| panic!("{stage:?} does not deserialise from {json}: {e}"));
    assert_eq!(
        serde_json::to_value(&*copy).unwrap(),
        json,
        "a JSON round trip must keep the settings"
    );
    copy.bind(spec)
        .unwrap_or_else(|e| panic!("{copy:?} rejects the plant's spec: {e}"));
    copy
}

/// A trial's details but for timings (entries named `…seconds`), which no run repeats.
fn untimed(details: &crate::Details) -> Vec<(&str, f64)> {
    details.iter().filter(|(k, _)| !k.ends_with("seconds")).collect()
}

/// Checks the shapes of a trial's rollout: `steps + 1` finite true and measured
/// states of the plant's width, `steps` finite inputs inside the input bounds.
fn check_rollout(r: &Rollout, spec: &crate::SystemSpec, steps: usize, trial: usize) {
    let (nx, nu) = (spec.state_dim(), spec.input_dim());
    assert_eq!(
        r.true_states.len(),
        steps + 1,
        "trial {trial}: steps + 1 true states"
    );
    assert_eq!(
        r.measured.len(),
        steps + 1,
        "trial {trial}: steps + 1 measured states"
    );
    assert_eq!(r.inputs.len(), steps, "trial {trial}: one input per step");
    for (t, (x, y)) in r.true_states.iter().zip(&r.measured).enumerate() {
        assert!(
            x.len() == nx && y.len() == nx && x.iter().chain(y).all(|v| v.is_finite()),
            "trial {trial}, step {t}: states must be {nx} finite numbers: {x:?} / {y:?}"
        );
    }
    for (t, u) in r.inputs.iter().enumerate() {
        assert_eq!(u.len(), nu, "trial {trial}, step {t}: {nu} inputs");
        for (v, b) in u.iter().zip(&spec.input_bounds) {
            assert!(
                v.is_finite() && *v >= b.lower - 1e-12 && *v <= b.upper + 1e-12,
                "trial {trial}, step {t}: input {v} outside [{}, {}]",
                b.lower,
                b.upper
            );
        }
    }
}

/// Checks the [`Stage`] contract on `setup` (the stage is bound to the plant's spec
/// first):
/// - `check` accepts the setup's tables (a table is present when the setup has it;
///   `[policy]` when `shared.policy` is set), and a JSON round trip (its plugin
///   registration) keeps its settings;
/// - a stage with trials runs `min(trials, stage.trials())` of them in sequence, each
///   fed the transitions of the ones before: every rollout has `steps + 1` finite
///   states and `steps` finite inputs inside the plant's bounds;
/// - it is deterministic: a copy made by the round trip, run the same way on the same
///   random streams, gives the same rollouts and details (timings, entries named
///   `…seconds`, aside) to the last bit;
/// - it resumes: for each trial after the first, a fresh copy restored from
///   [`Stage::state`] after the trial before (with that trial's model, handed-over
///   state and transitions) runs the same trial as the uninterrupted run;
/// - a stage without trials refuses `run_trial`, and its `prepare` leaves the
///   plant's state alone and is deterministic (the same handed-over policy and
///   details from two copies).
///
/// Returns the trials' outputs (for a stage without trials, none), for the caller's
/// own assertions.
pub fn check_stage(stage: &dyn Stage, setup: &StageSetup, trials: usize) -> Vec<TrialOutput> {
    let spec = setup.plant.spec();
    let tables = Tables::of(
        setup.model.is_some(),
        setup.optimizer,
        setup.cost.is_some(),
        setup.shared.policy.is_some(),
    );
    stage
        .check(tables)
        .unwrap_or_else(|e| panic!("{stage:?} rejects the setup's tables {tables:?}: {e}"));
    let fresh = || round_trip(stage, &spec);

    if stage.trials() == 0 {
        return check_preparation(fresh, setup, &spec);
    }
    let n = trials.min(stage.trials());
    assert!(n > 0, "check_stage needs at least one trial to run");

    // The uninterrupted run, with what it hands on after each trial.
    let mut run = Run::new(fresh(), setup);
    let mut outputs = Vec::with_capacity(n);
    let mut after: Vec<Handover> = Vec::new();
    for k in 0..n {
        let out = run.trial(setup, &spec, k);
        check_rollout(&out.rollout, &spec, setup.steps, k);
        after.push((
            run.stage.state(),
            run.model.as_ref().map(|m| m.clone_model()),
            run.shared.clone(),
            run.data.clone(),
        ));
        outputs.push(out);
    }

    // The same trials again from a copy: identical.
    let mut again = Run::new(fresh(), setup);
    for (k, out) in outputs.iter().enumerate() {
        let other = again.trial(setup, &spec, k);
        assert_eq!(
            (&other.rollout.true_states, &other.rollout.inputs),
            (&out.rollout.true_states, &out.rollout.inputs),
            "trial {k}: a copy of the stage on the same random streams must repeat the trial"
        );
        assert_eq!(
            untimed(&other.details),
            untimed(&out.details),
            "trial {k}: a repeated trial must report the same details (timings aside)"
        );
    }

    // Each later trial from a copy restored after the trial before it.
    for k in 1..n {
        let (state, model, shared, data) = &after[k - 1];
        let mut resumed = Run::new(fresh(), setup);
        resumed
            .stage
            .restore(state.clone())
            .unwrap_or_else(|e| panic!("restoring the state after trial {}: {e}", k - 1));
        resumed.model = model.as_ref().map(|m| m.clone_model());
        resumed.shared = shared.clone();
        resumed.data = data.clone();
        let other = resumed.trial(setup, &spec, k);
        assert_eq!(
            (&other.rollout.true_states, &other.rollout.inputs),
            (&outputs[k].rollout.true_states, &outputs[k].rollout.inputs),
            "trial {k}: a stage restored from the state after trial {} must run it as the uninterrupted one",
            k - 1
        );
    }
    outputs
}

/// The part of [`check_stage`] for a stage without trials.
fn check_preparation(
    fresh: impl Fn() -> Box<dyn Stage>,
    setup: &StageSetup,
    spec: &crate::SystemSpec,
) -> Vec<TrialOutput> {
    let prepare = |run: &mut Run| {
        let before = run.plant.state();
        let mut rng = ChaCha8Rng::seed_from_u64(999);
        let mut observer = Silent;
        let (stage, ctx) = run.context(setup, spec, 0, &mut rng, &mut observer);
        let prep = stage
            .prepare(ctx)
            .unwrap_or_else(|e| panic!("prepare failed: {e}"));
        assert_eq!(run.plant.state(), before, "prepare must not move the plant");
        prep
    };
    let (mut one, mut two) = (Run::new(fresh(), setup), Run::new(fresh(), setup));
    let (a, b) = (prepare(&mut one), prepare(&mut two));
    assert_eq!(
        untimed(&a.details),
        untimed(&b.details),
        "prepare must be deterministic (its details, timings aside)"
    );
    let params = |run: &Run| run.shared.policy.as_ref().map(|p| p.parameters());
    assert_eq!(
        params(&one),
        params(&two),
        "prepare must be deterministic (the policy it hands on)"
    );
    let mut rng = ChaCha8Rng::seed_from_u64(1000);
    let mut observer = Silent;
    let (stage, ctx) = one.context(setup, spec, 0, &mut rng, &mut observer);
    assert!(
        stage.run_trial(ctx).is_err(),
        "a stage without trials must refuse run_trial"
    );
    Vec::new()
}
