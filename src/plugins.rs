//! What plugins are linked in: the listing behind `ebpilco plugins`, and the checks
//! that each registered example config builds.

use std::path::Path;

use ebpilco_api::PluginInfo;
use ebpilco_api::config::{self, ConfigError};
use ebpilco_api::registry::registered;

use crate::experiment::PlantTable;

/// A document with one table named after its plugin kind (the table name is taken
/// from the first key, whatever it is).
#[derive(serde::Deserialize)]
#[serde(bound = "Box<T>: serde::de::DeserializeOwned", deny_unknown_fields)]
struct Only<T: ?Sized> {
    #[serde(
        alias = "plant",
        alias = "model",
        alias = "cost",
        alias = "optimizer",
        alias = "policy"
    )]
    #[allow(dead_code)]
    stage: Box<T>,
}

fn first_error<T: serde::de::DeserializeOwned>(src: &str) -> Option<String> {
    toml::from_str::<T>(src).err().map(|e| e.message().to_string())
}

/// Just `[[stages]]`, as stages are written in a config.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct StagesOnly {
    #[allow(dead_code)]
    stages: Vec<Box<dyn ebpilco_api::Stage>>,
}

/// The table header a plugin of `kind` is written under in a config: `[[stages]]` for
/// stages, `[kind]` for the others.
pub fn table_header(kind: &str) -> String {
    if kind == "stage" {
        "[[stages]]".to_string()
    } else {
        format!("[{kind}]")
    }
}

/// Just a `[model]` table.
#[derive(serde::Deserialize)]
struct ModelOnly {
    #[allow(dead_code)]
    model: Box<dyn ebpilco_api::DynamicsModel>,
}

/// The config table each plugin kind lives in.
pub const KINDS: &[&str] = &["plant", "model", "cost", "optimizer", "policy", "stage"];

/// A human-readable list of every registered plugin, grouped by kind; with
/// `examples`, each followed by its example table.
pub fn listing(examples: bool) -> String {
    let all = registered();
    let width = all.iter().map(|p| p.name.len()).max().unwrap_or(0);
    let mut out = String::new();
    for kind in KINDS {
        out.push_str(&format!("[{kind}]\n"));
        for p in all.iter().filter(|p| p.kind == *kind) {
            out.push_str(&format!("  {:width$}  {}\n", p.name, p.summary));
            if examples {
                out.push_str(&format!("\n    {}\n", table_header(kind)));
                for line in p.example.lines() {
                    out.push_str(&format!("    {line}\n"));
                }
                out.push('\n');
            }
        }
    }
    out
}

/// Deserialises `info`'s example as a table of its kind. Relative paths in examples
/// are relative to the working directory (the workspace root in tests).
pub fn build_example(info: &PluginInfo) -> Result<(), ConfigError> {
    let src = format!("{}\n{}", table_header(info.kind), info.example);
    let file = Path::new("<example>");
    match info.kind {
        "plant" => config::from_toml_str::<PlantTable>(&src, file).map(|_| ()),
        "model" => config::from_toml_str::<ModelOnly>(&src, file).map(|_| ()),
        "cost" => config::from_toml_str::<Only<dyn ebpilco_api::Cost>>(&src, file).map(|_| ()),
        "optimizer" => {
            config::from_toml_str::<Only<dyn ebpilco_api::TrajectoryOptimizer>>(&src, file).map(|_| ())
        }
        "policy" => config::from_toml_str::<Only<dyn ebpilco_api::Policy>>(&src, file).map(|_| ()),
        "stage" => config::from_toml_str::<StagesOnly>(&src, file).map(|_| ()),
        other => Err(ConfigError {
            file: file.into(),
            line: None,
            table: format!("[{other}]"),
            key: None,
            message: format!(
                "plugin {} has unknown kind {other:?}; known: {KINDS:?}",
                info.name
            ),
        }),
    }
}

/// The type names `typetag` itself knows for `kind`, read from the error it gives for
/// an unknown type. Used by tests to prove that no plugin is missing from the registry.
pub fn typetag_names(kind: &str) -> Vec<String> {
    let src = format!("[{kind}]\ntype = \"no-such-type\"\n");
    let message = match kind {
        "plant" => first_error::<PlantTable>(&src),
        "model" => first_error::<ModelOnly>(&src),
        "cost" => first_error::<Only<dyn ebpilco_api::Cost>>(&src),
        "optimizer" => first_error::<Only<dyn ebpilco_api::TrajectoryOptimizer>>(&src),
        "policy" => first_error::<Only<dyn ebpilco_api::Policy>>(&src),
        "stage" => first_error::<Only<dyn ebpilco_api::Stage>>(&src),
        _ => None,
    }
    .unwrap_or_default();
    let Some((_, expected)) = message.split_once(", expected") else {
        return Vec::new();
    };
    expected
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}
