//! The experiment runner: runs the stages of an [`ExperimentConfig`] trial by trial,
//! scores every trial, and writes everything about it to the run folder as soon as
//! the trial ends (atomically), so an interrupted run loses at most the trial in
//! progress and `--resume` continues from disk with the same result.
//!
//! Run folder:
//! ```text
//! config.toml              the resolved config (seed included; after extends, --plant, --set)
//! cartpole.urdf            a copy of each file the plant read (named relatively in config.toml)
//! summary.json             {"seed", "config", "seconds", "trials": [...]}, rewritten after each trial
//! trial_003/trajectory.csv t, true states, measured states (measured_*), inputs (blank on the last row)
//! trial_003/rollout.json   the same, bit-exact, for --resume
//! trial_003/metrics.json   cost, success, timings, stage details, seed
//! trial_003/policy.json    the policy applied (if any)
//! trial_003/model.json     the model as fitted for this trial (if any)
//! trial_003/state.json     every stage's state and the shared state after the trial
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use ebpilco_api::{
    Cost, Details, DynamicsModel, Error, Observer, Preparation, Result, Rollout, Shared, Stage, SystemSpec,
    TrajectoryOptimizer, Transitions, TrialContext, TrialOutput,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::experiment::ExperimentConfig;
use crate::fsutil::{io, write_atomic};
use crate::run_assets;
use crate::run_folder::{self, RunLock, Start};
use crate::table::Table;

/// One trial's entry in `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialSummary {
    /// Global trial index.
    pub trial: usize,
    /// The stage's type name.
    pub stage: String,
    /// Cumulative reporting cost over the trial's true states.
    pub cost: f64,
    /// Whether the trial met the success criterion.
    pub success: bool,
    /// Whether the trial met the config's `[hand_over]` criterion (absent without
    /// one: a stage that ends early then ends at `success`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand_over: Option<bool>,
    /// Wall-clock seconds: model fit + optimisation + rollout.
    pub seconds: f64,
    /// Seconds fitting the model.
    pub fit_seconds: f64,
    /// Seconds optimising.
    pub optimize_seconds: f64,
    /// Seconds on the plant.
    pub rollout_seconds: f64,
    /// Stage-specific numbers.
    #[serde(default)]
    pub details: Details,
    /// Whether the trial's `model.json` is a model of the stage's own (e.g.
    /// `McPilcoTrials`' `[stages.model]`) rather than the experiment's `[model]`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub stage_model: bool,
}

impl TrialSummary {
    /// Whether the trial ends a stage that ends early (`Stage::ends_on_success`): it
    /// met `[hand_over]`, or `[success]` when the config has no `[hand_over]`.
    pub fn ends_early_stage(&self) -> bool {
        self.hand_over.unwrap_or(self.success)
    }
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    /// The run's seed.
    pub seed: u64,
    /// The resolved config.
    pub config: serde_json::Value,
    /// Wall-clock seconds of all trials so far.
    pub seconds: f64,
    /// Every finished trial.
    pub trials: Vec<TrialSummary>,
}

/// What `state.json` holds: enough to continue after the trial — each stage's
/// runtime state ([`Stage::state`]; the settings come from `config.toml`) and the
/// state the stages share.
#[derive(Debug, Serialize, Deserialize)]
struct RunState {
    /// One entry per stage, in config order. Folders written before stages kept their
    /// state apart hold each whole stage here, under `stages`; [`Stage::restore`]
    /// picks its keys out of it.
    #[serde(alias = "stages")]
    stage_states: Vec<serde_json::Value>,
    shared: Shared,
}

/// A configured experiment, ready to run into a folder.
pub struct Runner {
    config: ExperimentConfig,
    spec: SystemSpec,
    steps: usize,
    out: PathBuf,
}

/// The trial's random stream: the seed, and the trial index as the ChaCha stream, so
/// any trial draws the same numbers whether or not the run was resumed.
pub fn trial_rng(seed: u64, trial: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(trial as u64);
    rng
}

/// The random stream of the preparation stages before `trial` (pretraining): apart
/// from every trial's own stream.
pub fn preparation_rng(seed: u64, trial: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream((1u64 << 40) | trial as u64);
    rng
}

/// The small files people read (`summary.json`, `metrics.json`): indented.
fn json<T: Serialize + ?Sized>(value: &T) -> Result<String> {
    serde_json::to_string_pretty(value).map_err(|e| Error::invalid("serialising run output", e.to_string()))
}

/// The bulk (resume state, rollouts, models, policies): without indentation, about
/// half the size; `jq .` shows it indented.
fn data_json<T: Serialize + ?Sized>(value: &T) -> Result<String> {
    serde_json::to_string(value).map_err(|e| Error::invalid("serialising run output", e.to_string()))
}

impl Runner {
    /// A runner for `config` (checked) writing into `out`.
    pub fn new(mut config: ExperimentConfig, out: &Path) -> Result<Self> {
        config.bind()?;
        if config.stages.is_empty() {
            return Err(Error::invalid(
                "[[stages]]",
                "the config has no stages, so a run would do nothing; add at least one",
            ));
        }
        let spec = config.plant.spec();
        let steps = config.rollout.check(spec.dt, spec.state_dim())?;
        Ok(Runner {
            config,
            spec,
            steps,
            out: out.to_path_buf(),
        })
    }

    /// Total trials of all stages.
    pub fn total_trials(&self) -> usize {
        self.config.stages.iter().map(|s| s.trials()).sum()
    }

    fn trial_dir(&self, trial: usize) -> PathBuf {
        self.out.join(format!("trial_{trial:03}"))
    }

    /// Runs the experiment, holding the folder's lock throughout (see
    /// [`run_folder`]). [`Start::Fresh`] needs an empty folder; [`Start::Resume`]
    /// continues after the last complete trial in the folder (which must hold a run of
    /// the same config and seed); [`Start::Overwrite`] replaces the run there. Stops
    /// after `max_trials` trials in all when given (as if interrupted there).
    pub fn run(
        &mut self,
        start: Start,
        max_trials: Option<usize>,
        observer: &mut dyn Observer,
    ) -> Result<Summary> {
        let lock = RunLock::acquire(&self.out)?;
        run_folder::prepare(&self.out, start, &lock)?;
        let resume = start == Start::Resume;
        // The folder keeps copies of the plant's files and its config names them
        // relatively: no path of this machine ends up in config.toml or summary.json.
        let assets = run_assets::relocate(self.config.plant.as_mut())?;
        let config_toml =
            toml::to_string(&self.config).map_err(|e| Error::invalid("config", e.to_string()))?;
        let config_json =
            serde_json::to_value(&self.config).map_err(|e| Error::invalid("config", e.to_string()))?;
        let mut summary = Summary {
            seed: self.config.seed,
            config: config_json,
            seconds: 0.0,
            trials: Vec::new(),
        };
        let mut data = Transitions::default();
        let mut shared = Shared::default();
        let mut stages: Vec<Box<dyn Stage>> = self.config.stages.clone();
        let mut next = 0;
        if resume {
            next = self.restore(&mut summary, &mut data, &mut shared, &mut stages)?;
            if next > 0 {
                run_assets::check_unchanged(&self.out, &assets)?;
            }
        }
        if next > 0 && next >= self.total_trials() {
            observer.message(&format!("the run is finished ({next} trials): nothing to do"));
        } else if next > 0 {
            observer.phase(&format!("resuming after {next} complete trial(s)"));
        } else {
            // A fresh run, or a resume with no complete trial to continue from (a run
            // killed during its first trial): start as new.
            run_assets::write(&self.out, &assets)?;
            write_atomic(&self.out.join("config.toml"), config_toml.as_bytes())?;
            if let Some(policy) = &self.config.policy {
                // The policy's own random stream: after every trial's.
                let mut policy = policy.clone();
                policy.initialize(&self.spec, &mut trial_rng(self.config.seed, usize::MAX))?;
                shared.policy = Some(policy);
            }
        }
        let total = self.total_trials();
        let limit = max_trials.unwrap_or(total).min(total);
        let mut trial = 0;
        // Stages without trials waiting for the next trial (see `Stage::prepare`).
        let mut pending: Vec<usize> = Vec::new();
        // Trials a stage that ended early left to the next one (`Stage::ends_on_success`).
        let mut handed_over = 0;
        for s in 0..stages.len() {
            if stages[s].trials() == 0 {
                pending.push(s);
                continue;
            }
            let budget = stages[s].trials() + handed_over;
            handed_over = 0;
            for local in 0..budget {
                if trial >= limit {
                    return Ok(summary);
                }
                let ends_stage = if trial < next {
                    // Done before a resume: its recorded outcome replays the schedule.
                    summary.trials[trial].ends_early_stage()
                } else {
                    let name = ebpilco_api::registry::type_name_of(stages[s].as_ref());
                    let mut prepared = Preparation::default();
                    if local == 0 {
                        for &p in &pending {
                            let prep_name = ebpilco_api::registry::type_name_of(stages[p].as_ref());
                            observer.message(&format!("before trial {}: {prep_name}", trial + 1));
                            let mut rng = preparation_rng(self.config.seed, trial);
                            let done = stages[p].prepare(self.context(
                                trial,
                                &data,
                                &mut rng,
                                observer,
                                &mut shared,
                            ))?;
                            prepared.fit_seconds += done.fit_seconds;
                            prepared.optimize_seconds += done.optimize_seconds;
                            prepared.details.extend(done.details);
                        }
                    }
                    observer.phase(&format!("trial {} of {total}: {name}", trial + 1));
                    let mut rng = trial_rng(self.config.seed, trial);
                    let mut output =
                        stages[s].run_trial(self.context(trial, &data, &mut rng, observer, &mut shared))?;
                    output.fit_seconds += prepared.fit_seconds;
                    output.optimize_seconds += prepared.optimize_seconds;
                    output.details.extend(prepared.details);
                    let entry = self.record(trial, &name, &output)?;
                    data.push_trajectory(&output.rollout.measured, &output.rollout.inputs);
                    let state = RunState {
                        stage_states: stages.iter().map(|s| s.state()).collect(),
                        shared: shared.clone(),
                    };
                    write_atomic(
                        &self.trial_dir(trial).join("state.json"),
                        data_json(&state)?.as_bytes(),
                    )?;
                    let ends_stage = entry.ends_early_stage();
                    summary.seconds += entry.seconds;
                    summary.trials.push(entry);
                    write_atomic(&self.out.join("summary.json"), json(&summary)?.as_bytes())?;
                    ends_stage
                };
                trial += 1;
                if ends_stage && stages[s].ends_on_success() && local + 1 < budget {
                    handed_over = budget - (local + 1);
                    if trial > next {
                        let table = if self.config.hand_over.is_some() {
                            "[hand_over]"
                        } else {
                            "[success]"
                        };
                        observer.message(&format!(
                        "trial {trial} met {table}: {} hands its {handed_over} unused trial(s) to the next stage",
                            ebpilco_api::registry::type_name_of(stages[s].as_ref())
                        ));
                    }
                    break;
                }
            }
            pending.clear();
        }
        Ok(summary)
    }

    /// The context of trial `trial` for a stage.
    fn context<'a>(
        &'a mut self,
        trial: usize,
        data: &'a Transitions,
        rng: &'a mut ChaCha8Rng,
        observer: &'a mut dyn Observer,
        shared: &'a mut Shared,
    ) -> TrialContext<'a> {
        TrialContext {
            trial,
            spec: &self.spec,
            plant: self.config.plant.as_mut(),
            // Explicit casts: the trait objects' lifetimes shorten to the context's
            // only by coercion, which `Option` does not do.
            model: self
                .config
                .model
                .as_mut()
                .map(|m| m.as_mut() as &mut dyn DynamicsModel),
            optimizer: self
                .config
                .optimizer
                .as_ref()
                .map(|o| o.as_ref() as &dyn TrajectoryOptimizer),
            cost: self.config.cost.as_ref().map(|c| c.as_ref() as &dyn Cost),
            data,
            rollout: &self.config.rollout,
            steps: self.steps,
            rng,
            observer,
            shared,
        }
    }

    /// Scores a trial and writes its files (all but `state.json`).
    fn record(&self, trial: usize, stage: &str, out: &TrialOutput) -> Result<TrialSummary> {
        let dir = self.trial_dir(trial);
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let r = &out.rollout;
        let cost = r.cost_sum(self.config.report_cost.as_ref());
        let success = self.config.success.evaluate(&r.true_states, self.spec.dt);
        let hand_over = self.config.hand_over.as_ref();
        let entry = TrialSummary {
            trial,
            stage: stage.to_string(),
            cost,
            success,
            hand_over: hand_over.map(|h| h.evaluate(&r.true_states, self.spec.dt)),
            seconds: out.fit_seconds + out.optimize_seconds + out.rollout_seconds,
            fit_seconds: out.fit_seconds,
            optimize_seconds: out.optimize_seconds,
            rollout_seconds: out.rollout_seconds,
            details: out.details.clone(),
            stage_model: out.model.is_some(),
        };
        write_atomic(
            &dir.join("trajectory.csv"),
            trajectory_csv(&self.spec, r).as_bytes(),
        )?;
        write_atomic(&dir.join("rollout.json"), data_json(r)?.as_bytes())?;
        let metrics = serde_json::json!({ "seed": self.config.seed, "metrics": &entry });
        write_atomic(&dir.join("metrics.json"), json(&metrics)?.as_bytes())?;
        if let Some(p) = &out.policy {
            write_atomic(&dir.join("policy.json"), data_json(p)?.as_bytes())?;
        }
        let model = out.model.as_deref().or(self.config.model.as_deref());
        if let Some(m) = model.filter(|m| m.spec().is_some()) {
            write_atomic(&dir.join("model.json"), data_json(m)?.as_bytes())?;
        }
        Ok(entry)
    }

    /// Reads back every complete trial; returns how many there are.
    fn restore(
        &mut self,
        summary: &mut Summary,
        data: &mut Transitions,
        shared: &mut Shared,
        stages: &mut Vec<Box<dyn Stage>>,
    ) -> Result<usize> {
        let read = |path: PathBuf| std::fs::read_to_string(&path).map_err(io(&path));
        let mut done = 0;
        while self.trial_dir(done).join("state.json").exists() {
            done += 1;
        }
        let config_toml =
            toml::to_string(&self.config).map_err(|e| Error::invalid("config", e.to_string()))?;
        let recorded = self.out.join("config.toml");
        if done == 0 && !recorded.exists() {
            return Ok(0);
        }
        // Also without a complete trial: the folder's partial trial is another run's.
        if read(recorded)? != config_toml {
            return Err(Error::invalid(
                self.out.display().to_string(),
                "holds a run of another config or seed; resume needs the same ones",
            ));
        }
        // A finished run's summary lists every trial: the completion marker. A folder
        // compacted by `repeat --keep final` has no resume state left, and needs none.
        let total = self.total_trials();
        if let Ok(finished) = crate::stats::discover::read_run(&self.out)
            && finished.trials.len() >= total
            && done < total
        {
            summary.seconds = finished.trials.iter().map(|t| t.seconds).sum();
            summary.trials = finished.trials;
            return Ok(summary.trials.len());
        }
        if done == 0 {
            return Ok(0);
        }
        for t in 0..done {
            let unreadable = |path: PathBuf| {
                move |e: serde_json::Error| {
                    Error::invalid(path.display().to_string(), format!("unreadable: {e}"))
                }
            };
            let path = self.trial_dir(t).join("rollout.json");
            let r: Rollout = serde_json::from_str(&read(path.clone())?).map_err(unreadable(path))?;
            data.push_trajectory(&r.measured, &r.inputs);
            // Each trial's own metrics.json (written before its state.json) is the
            // record; summary.json may lag one trial behind a kill.
            let path = self.trial_dir(t).join("metrics.json");
            let metrics: serde_json::Value =
                serde_json::from_str(&read(path.clone())?).map_err(unreadable(path.clone()))?;
            let mut entry: TrialSummary =
                serde_json::from_value(metrics["metrics"].clone()).map_err(unreadable(path))?;
            if entry.hand_over.is_none() {
                // A trial recorded without `[hand_over]` (taken over from a run whose
                // config lacks it, e.g. GP-iLQR's trials continued as EB-MC-PILCO's
                // exploration) is judged on its rollout, as this run would have.
                let hand_over = self.config.hand_over.as_ref();
                entry.hand_over = hand_over.map(|h| h.evaluate(&r.true_states, self.spec.dt));
            }
            summary.trials.push(entry);
        }
        summary.seconds = summary.trials.iter().map(|t| t.seconds).sum();
        let last = self.trial_dir(done - 1);
        let state_path = last.join("state.json");
        let state: RunState = serde_json::from_str(&read(state_path.clone())?).map_err(|e| {
            Error::invalid(
                state_path.display().to_string(),
                format!(
                    "trial {done}'s resume state is unreadable ({e}); delete that trial's folder to resume from the trial before it"
                ),
            )
        })?;
        if state.stage_states.len() != stages.len() {
            return Err(Error::invalid(
                state_path.display().to_string(),
                format!(
                    "holds the state of {} stage(s), the config has {}",
                    state.stage_states.len(),
                    stages.len()
                ),
            ));
        }
        for (stage, saved) in stages.iter_mut().zip(state.stage_states) {
            stage.restore(saved).map_err(|e| {
                Error::invalid(
                    state_path.display().to_string(),
                    format!("cannot restore a stage: {e}"),
                )
            })?;
        }
        *shared = state.shared;
        // `[model]` as last fitted: the latest trial's model.json that is not a stage's
        // own model (that one is restored with its stage's state).
        let experiment_model = (0..done)
            .rev()
            .find(|&t| !summary.trials[t].stage_model)
            .map(|t| self.trial_dir(t).join("model.json"))
            .filter(|file| file.exists());
        if let Some(model_file) = experiment_model {
            let model: Box<dyn DynamicsModel> = serde_json::from_str(&read(model_file)?)
                .map_err(|e| Error::invalid("model.json", e.to_string()))?;
            self.config.model = Some(model);
        }
        Ok(done)
    }
}

/// `t, <states>, measured_<states>, <inputs>`; the last row has no inputs (blank).
fn trajectory_csv(spec: &SystemSpec, r: &Rollout) -> String {
    let mut header = vec!["t".to_string()];
    header.extend(spec.state_names.iter().cloned());
    header.extend(spec.state_names.iter().map(|s| format!("measured_{s}")));
    header.extend(spec.input_names.iter().cloned());
    let blank = vec![f64::NAN; spec.input_dim()];
    let rows: Vec<Vec<f64>> = (0..r.true_states.len())
        .map(|t| {
            let time = (t as f64 * spec.dt * 1e9).round() / 1e9;
            let mut row = vec![time];
            row.extend(&r.true_states[t]);
            row.extend(&r.measured[t]);
            row.extend(r.inputs.get(t).unwrap_or(&blank));
            row
        })
        .collect();
    Table { header, rows }.to_csv()
}

/// Wall-clock seconds since `start`.
pub fn since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64()
}
