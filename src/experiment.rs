//! The experiment config: the TOML file that composes plugins into a pipeline.

use std::path::Path;

use ebpilco_api::config::{self, ConfigError};
use ebpilco_api::{DynamicsModel, Plant};
use serde::{Deserialize, Serialize};

/// A whole experiment file. Every table is a plugin chosen by its `type` key.
///
/// ```toml
/// [plant]
/// type = "CartPoleOde"
/// pole_length = 0.5
/// ```
///
/// Unknown tables and keys are errors; so is a missing `type`. Later stages of the
/// pipeline (model, policy, costs, stages) add their tables here.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// The system being controlled.
    pub plant: Box<dyn Plant>,
    /// The dynamics model learned from the plant's data (or a known model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<Box<dyn DynamicsModel>>,
}

impl ExperimentConfig {
    /// Loads and validates the experiment file at `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        config::load(path)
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
    /// Loads the `[plant]` and `[model]` tables of the config file at `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        config::load(path)
    }
}
