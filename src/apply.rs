//! `ebpilco apply`: replays a finished run's learned policy on a plant — the run's
//! own or another config's `[plant]` — for a number of episodes, with the run's
//! rollout settings (horizon, measurement noise, initial-state distribution),
//! success criterion and reporting cost, any of them changed by `--set` (a
//! robustness check: no measurement noise, a wider initial spread, a heavier link).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use ebpilco_api::{DynamicsModel, Policy};
use ebpilco_plants::PlantModel;
use serde::Serialize;

use crate::ExperimentConfig;
use crate::closed_loop::{ClosedLoop, closed_loop};
use crate::episodes::Episodes;
use crate::stats::discover::{self, load_trial_json};
use crate::stats::percentile::percentile;
use ebpilco_api::config::Overrides;

/// What to replay, where, and how often.
#[derive(Debug, Clone)]
pub struct ApplyOptions {
    /// The run folder.
    pub run_dir: PathBuf,
    /// A config whose `[plant]` to use instead of the run's own.
    pub plant: Option<PathBuf>,
    /// Episodes.
    pub episodes: usize,
    /// Seed of the episodes (default: the run's seed).
    pub seed: Option<u64>,
    /// The trial whose policy to replay (default: the final one).
    pub trial: Option<usize>,
    /// `KEY=VALUE` overrides of the run's config, applied after `plant` as in `run
    /// --set`: `rollout.noise_std=0` replays without measurement noise,
    /// `rollout.x0_var=0.0025` from a wider initial-state spread.
    pub set: Vec<String>,
    /// `--x0-std`: the initial state's std, one value for the positions and angles
    /// or one per state (see [`crate::episodes::x0_std_per_state`]); none: the
    /// config's `rollout.x0_var`.
    pub x0_std: Option<Vec<f64>>,
    /// `--linearize-at`: a state (one value per state) at which to linearise the
    /// policy's closed loop on the plant and on the trial's model ([`crate::closed_loop`]).
    pub linearize_at: Option<Vec<f64>>,
    /// The time step at which a time-varying policy is linearised (none: the
    /// trial's last step).
    pub linearize_step: Option<usize>,
}

/// The outcome of `apply`, printed as its JSON line.
#[derive(Debug, Clone, Serialize)]
pub struct ApplyReport {
    /// The run folder.
    pub run: String,
    /// The trial whose policy was replayed.
    pub trial: usize,
    /// The plant's config (`None`: the run's own plant).
    pub plant: Option<String>,
    /// The seed of the episodes.
    pub seed: u64,
    /// The `--set` overrides the episodes ran with (empty: the run's own settings).
    pub set: Vec<String>,
    /// The initial state's std per state that `--x0-std` set (none: `rollout.x0_var`).
    pub x0_std: Option<Vec<f64>>,
    /// The reporting cost of each episode (summed over its time steps).
    pub costs: Vec<f64>,
    /// Whether each episode met the success criterion.
    pub successes: Vec<bool>,
    /// The success conditions' short names ([`crate::success::SuccessCriterion::labels`]).
    pub conditions: Vec<String>,
    /// Per episode and condition, the largest deviation in the success window as a
    /// fraction of the tolerance (below 1: the condition held).
    pub worst: Vec<Vec<f64>>,
    /// Fraction of successful episodes.
    pub success_rate: f64,
    /// Median of `costs` (linear interpolation).
    pub median_cost: f64,
    /// The cost the run recorded for that trial (on its own plant, with whatever
    /// exploration noise the stage added).
    pub recorded_cost: f64,
    /// With `--linearize-at`: the policy's closed loop there, linearised.
    pub closed_loop: Option<ClosedLoop>,
}

/// Replays the policy and returns the report (printing nothing).
pub fn apply(opts: &ApplyOptions) -> Result<ApplyReport> {
    if opts.episodes == 0 {
        bail!("--episodes must be positive");
    }
    let dir = &opts.run_dir;
    let config_file = dir.join("config.toml");
    if !config_file.is_file() {
        bail!(
            "{}: no such file; RUN_DIR must be a folder written by `ebpilco run`",
            config_file.display()
        );
    }
    // The run's own config, for its plant's interface; the episodes use it with the
    // overrides (`--plant`, then `--set`), composed as `run` composes them.
    let own_cfg = ExperimentConfig::load(&config_file)?;
    let cfg = if opts.plant.is_none() && opts.set.is_empty() {
        own_cfg
    } else {
        let overrides = Overrides {
            plant: opts.plant.clone(),
            set: opts.set.clone(),
        };
        let cfg = ExperimentConfig::load_with(&config_file, &overrides)?;
        let (own, spec) = (own_cfg.plant.spec(), cfg.plant.spec());
        if own.state_names != spec.state_names || own.input_names != spec.input_names || own.dt != spec.dt {
            bail!(
                "{}: its plant (states {:?}, inputs {:?}, dt {}) does not match the run's (states {:?}, inputs {:?}, dt {})",
                opts.plant.as_deref().unwrap_or(Path::new("--set")).display(),
                spec.state_names,
                spec.input_names,
                spec.dt,
                own.state_names,
                own.input_names,
                own.dt
            );
        }
        cfg
    };
    let run = discover::read_run(dir)?;
    let trial = match opts.trial {
        Some(t) => {
            if t >= run.expected_trials {
                bail!(
                    "--trial {t}: the run has trials 0 to {}",
                    run.expected_trials.saturating_sub(1)
                );
            }
            t
        }
        None => {
            if !run.is_complete() {
                bail!(
                    "{}: the run is incomplete ({} of {} trials); finish it with `ebpilco run --resume` or pick a finished one with --trial",
                    dir.display(),
                    run.trials.len(),
                    run.expected_trials
                );
            }
            run.expected_trials
                .checked_sub(1)
                .with_context(|| format!("{}: the run's config has no trials", dir.display()))?
        }
    };
    let trial_dir = dir.join(format!("trial_{trial:03}"));
    let Some(recorded) = run.trials.iter().find(|t| t.trial == trial) else {
        bail!("{}: trial {trial} has not finished", trial_dir.display());
    };
    let policy_file = trial_dir.join("policy.json");
    let text = std::fs::read_to_string(&policy_file).with_context(|| {
        format!(
            "{}: cannot read (trial {trial}, {}: it may not have applied a policy, or the folder is compacted — `repeat --keep final` keeps only the final trial's)",
            policy_file.display(),
            recorded.stage
        )
    })?;
    let policy: Box<dyn Policy> =
        serde_json::from_str(&text).with_context(|| format!("{}: not a policy", policy_file.display()))?;
    // Loading bound the report cost and the success conditions to the plant the policy
    // is replayed on: their geometry (tip, link lengths) comes from it.
    let mut plant = cfg.plant.clone();
    let spec = plant.spec();
    let steps = cfg.rollout.check(spec.dt, spec.state_dim())?;
    let closed_loop = match &opts.linearize_at {
        Some(state) => {
            let model_file = trial_dir.join("model.json");
            let model: Option<Box<dyn DynamicsModel>> = if model_file.is_file() {
                Some(load_trial_json(&model_file)?)
            } else {
                None
            };
            let plant = PlantModel::new(cfg.plant.clone());
            // By default a time-varying controller is linearised at its trial's last
            // step, where a goal is held.
            let step = opts.linearize_step.unwrap_or(steps.saturating_sub(1));
            Some(closed_loop(
                policy.as_ref(),
                step,
                state,
                &plant,
                model.as_deref(),
            )?)
        }
        None => None,
    };
    let x_mean = cfg.rollout.mean(&plant.rest_state());
    let seed = opts.seed.unwrap_or(cfg.seed);
    let x0_std = opts
        .x0_std
        .as_deref()
        .map(|given| crate::episodes::x0_std_per_state(given, &spec, &cfg.rollout.x0_var))
        .transpose()?;
    let episodes = Episodes {
        x_mean: &x_mean,
        settings: &cfg.rollout,
        steps,
        seed,
        success: &cfg.success,
        report_cost: Some(cfg.report_cost.as_ref()),
        x0_std: x0_std.as_deref(),
    }
    .run(plant.as_mut(), policy.as_ref(), opts.episodes)?;
    let costs: Vec<f64> = episodes.iter().map(|e| e.cost).collect();
    let successes: Vec<bool> = episodes.iter().map(|e| e.success).collect();
    let worst: Vec<Vec<f64>> = episodes.iter().map(|e| e.worst.clone()).collect();
    Ok(ApplyReport {
        run: dir.display().to_string(),
        trial,
        plant: opts.plant.as_ref().map(|p| p.display().to_string()),
        set: opts.set.clone(),
        x0_std,
        seed,
        success_rate: successes.iter().filter(|&&s| s).count() as f64 / successes.len() as f64,
        median_cost: percentile(&costs, 50.0).unwrap_or(f64::NAN),
        costs,
        successes,
        conditions: cfg.success.labels(),
        worst,
        recorded_cost: recorded.cost,
        closed_loop,
    })
}
