//! The experiment config: the TOML file that composes plugins into a pipeline.

use std::path::Path;

use ebpilco_api::config::{self, ConfigError, Overrides};
use ebpilco_api::{Cost, DynamicsModel, Plant, Policy, RolloutSettings, Stage, TrajectoryOptimizer};

use crate::success::SuccessCriterion;
use serde::{Deserialize, Serialize};

/// A whole experiment file. Every table is a plugin chosen by its `type` key.
///
/// ```toml
/// [plant]
/// type = "CartPoleOde"
/// pole_length = 0.5
/// ```
///
/// Unknown tables and keys are errors; so is a missing `type`. An algorithm is the
/// list of `[[stages]]`; every trial of every stage is one rollout on the plant.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Seed of the run (`--seed` overrides it). Every random draw derives from it.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// The system being controlled.
    pub plant: Box<dyn Plant>,
    /// The dynamics model learned from the plant's data (or a known model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<Box<dyn DynamicsModel>>,
    /// The policy that learning stages optimise (initialised from the seed at the
    /// start of a run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<Box<dyn Policy>>,
    /// The trajectory optimiser (iLQR) for stages that plan, and for `ebpilco plan`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimizer: Option<Box<dyn TrajectoryOptimizer>>,
    /// The cost the trajectory optimiser minimises.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cost: Option<Box<dyn Cost>>,
    /// The cost every trial is scored with (the paper: PILCO's tip-distance cost,
    /// `TipCost`). Required: what "cost" means depends on the robot.
    pub report_cost: Box<dyn Cost>,
    /// Horizon, measurement noise and initial-state distribution of every trial.
    #[serde(default)]
    pub rollout: RolloutSettings,
    /// When a trial counts as solving the task. Required, like `report_cost`.
    pub success: SuccessCriterion,
    /// When a stage that ends early (`until_success`) hands its unused trials to the
    /// next stage, if not at `[success]`: a criterion of the same form, usually a
    /// looser one (the poles up, the cart not yet back), so that the next stage
    /// refines a controller that nearly works instead of the exploration spending
    /// trials on the last centimetres. Absent: `[success]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand_over: Option<SuccessCriterion>,
    /// The algorithm: its stages in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stages: Vec<Box<dyn Stage>>,
}

/// A check of the loaded config (no line or key to point at) as an error naming the
/// file and, when there is one, the table.
fn whole_file_error(path: &Path, table: &str, e: ebpilco_api::Error) -> ConfigError {
    ConfigError {
        file: path.to_path_buf(),
        line: None,
        table: table.into(),
        key: None,
        message: e.to_string(),
    }
}

fn default_seed() -> u64 {
    1
}

impl ExperimentConfig {
    /// Loads the experiment file at `path` (with its `extends` chain) and checks it as
    /// a whole ([`Self::bind`]).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::load_with(path, &Overrides::default())
    }

    /// [`Self::load`] with command-line overrides (`--plant`, `--set`) on top; see
    /// [`config::compose`] for the order and the merge rules.
    pub fn load_with(path: &Path, overrides: &Overrides) -> Result<Self, ConfigError> {
        let mut cfg: Self = config::load_with(path, overrides)?;
        cfg.bind().map_err(|e| whole_file_error(path, "", e))?;
        Ok(cfg)
    }

    /// Checks what no single table can and binds every table that needs the plant
    /// to its spec: the horizon against the plant's `dt`, the costs and the success
    /// criterion against the spec (names, indices, links), the model's and the
    /// optimiser's settings against the spec (lengthscales, input weights), the success window
    /// against the horizon, and that every stage has the model, optimiser and cost it
    /// needs. Errors name the table.
    pub fn bind(&mut self) -> ebpilco_api::Result<()> {
        let spec = self.plant.spec();
        self.rollout.check(spec.dt, spec.state_dim())?;
        self.bind_plant_tables(&spec)?;
        if let Some(model) = &self.model {
            model
                .check(&spec)
                .map_err(|e| ebpilco_api::Error::invalid("[model]", e.to_string()))?;
        }
        if let Some(optimizer) = &self.optimizer {
            optimizer
                .check(&spec)
                .map_err(|e| ebpilco_api::Error::invalid("[optimizer]", e.to_string()))?;
        }
        if let Some(policy) = &self.policy {
            // The check a fresh run makes when it initialises the policy, made on a copy
            // now, so that `check` refuses what `run` would (`basis = 0`, say).
            use rand::SeedableRng;
            policy
                .clone()
                .initialize(&spec, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0))
                .map_err(|e| ebpilco_api::Error::invalid("[policy]", e.to_string()))?;
        }
        let criteria = std::iter::once(("[success]", &self.success))
            .chain(self.hand_over.as_ref().map(|h| ("[hand_over]", h)));
        for (table, criterion) in criteria {
            if criterion.window > self.rollout.horizon + 1e-9 {
                return Err(ebpilco_api::Error::invalid(
                    format!("{table} `window`"),
                    format!(
                        "is {} s, longer than the [rollout] horizon of {} s",
                        criterion.window, self.rollout.horizon
                    ),
                ));
            }
        }
        if self.hand_over.is_some() && !self.stages.iter().any(|s| s.ends_on_success()) {
            return Err(ebpilco_api::Error::invalid(
                "[hand_over]",
                "has no effect: no stage ends early (`until_success = true`) to hand over at it",
            ));
        }
        if let Some(last) = self.stages.last().filter(|s| s.trials() == 0) {
            return Err(ebpilco_api::Error::invalid(
                format!("[[stages]] #{}", self.stages.len()),
                format!(
                    "{} has no trials of its own and prepares the next stage, but none follows",
                    ebpilco_api::registry::type_name_of(last.as_ref())
                ),
            ));
        }
        let mut trials_before = 0;
        for (i, stage) in self.stages.iter().enumerate() {
            let learned = self.model.as_ref().is_some_and(|m| m.learns_from_data());
            if stage.learns_from_earlier_trials() && learned && trials_before == 0 {
                return Err(ebpilco_api::Error::invalid(
                    format!("[[stages]] #{}", i + 1),
                    format!(
                        "{} fits the [model] on the trials before it, but no stage before it runs a trial; start with a RandomExploration stage",
                        ebpilco_api::registry::type_name_of(stage.as_ref())
                    ),
                ));
            }
            trials_before += stage.trials();
        }
        let with_trials: Vec<usize> = (0..self.stages.len())
            .filter(|&i| self.stages[i].trials() > 0)
            .collect();
        if let Some(&last) = with_trials.last().filter(|&&i| self.stages[i].ends_on_success()) {
            return Err(ebpilco_api::Error::invalid(
                format!("[[stages]] #{}", last + 1),
                format!(
                    "{} ends at its first successful trial and hands its unused trials to the next stage, but no stage with trials follows",
                    ebpilco_api::registry::type_name_of(self.stages[last].as_ref())
                ),
            ));
        }
        let tables = ebpilco_api::Tables::of(
            self.model.is_some(),
            self.optimizer.as_deref(),
            self.cost.is_some(),
            self.policy.is_some(),
        );
        for (i, stage) in self.stages.iter_mut().enumerate() {
            let table = format!("[[stages]] #{}", i + 1);
            stage
                .bind(&spec)
                .map_err(|e| ebpilco_api::Error::invalid(table.clone(), e.to_string()))?;
            stage
                .check(tables)
                .map_err(|e| ebpilco_api::Error::invalid(table, e.to_string()))?;
        }
        Ok(())
    }

    /// Binds the tables whose meaning depends on the plant — the costs and the
    /// success and hand-over criteria — to `spec`: used on load, and again when a run is replayed
    /// on another plant (their geometry then comes from that plant).
    pub fn bind_plant_tables(&mut self, spec: &ebpilco_api::SystemSpec) -> ebpilco_api::Result<()> {
        self.success.bind(spec)?;
        if let Some(h) = &mut self.hand_over {
            h.bind_table("hand_over", spec)?;
        }
        self.report_cost
            .bind(spec)
            .map_err(|e| ebpilco_api::Error::invalid("[report_cost]", e.to_string()))?;
        if let Some(c) = &mut self.cost {
            c.bind(spec)
                .map_err(|e| ebpilco_api::Error::invalid("[cost]", e.to_string()))?;
        }
        Ok(())
    }

    /// The config with every default filled in, as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a loaded config always serialises")
    }
}

/// Just the `[plant]` table of a config file; every other table is ignored, so any
/// experiment file works where only its plant is needed (`ebpilco simulate`).
#[derive(Debug, Deserialize)]
pub struct PlantTable {
    /// The system being controlled.
    pub plant: Box<dyn Plant>,
}

impl PlantTable {
    /// Loads the `[plant]` table of the config file at `path`.
    pub fn load(path: &Path) -> Result<Box<dyn Plant>, ConfigError> {
        config::load::<PlantTable>(path).map(|t| t.plant)
    }
}

/// The `[plant]` and `[model]` tables of a config file (`ebpilco model fit`).
#[derive(Debug, Deserialize)]
pub struct ModelTable {
    /// The plant, for its spec.
    pub plant: Box<dyn Plant>,
    /// The model.
    pub model: Box<dyn DynamicsModel>,
}

impl ModelTable {
    /// Loads the `[plant]` and `[model]` tables of the config file at `path` and
    /// checks the model's settings against the plant (`DynamicsModel::check`).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let table: Self = config::load(path)?;
        table
            .model
            .check(&table.plant.spec())
            .map_err(|e| whole_file_error(path, "model", e))?;
        Ok(table)
    }
}
