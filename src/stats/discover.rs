//! Finding finished run folders under the folders given to `aggregate`/`compare`.
//!
//! A run folder is a directory holding both `config.toml` and `summary.json` (what
//! `ebpilco run` writes); the search descends into every other directory, so a
//! path may be a run folder, a config folder of `seed<N>` folders, or a `repeat`
//! folder of config folders. (An aggregate's own `summary.json` has no
//! `config.toml` beside it, so it is never taken for a run.)
//!
//! The method of a run is named after its folder: `…/<method>/seed<N>` (the layout
//! of `repeat`) gives `<method>`; otherwise a trailing `-seed<N>` (the default name
//! of `ebpilco run`) is dropped from the folder name. The runs of one method must
//! have the same config apart from the seed, and distinct seeds; anything else is
//! an error rather than an average over different experiments.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::runner::{Summary, TrialSummary};

/// One run folder as read back.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// The method (see the module documentation).
    pub method: String,
    /// The run folder.
    pub dir: PathBuf,
    /// The run's seed.
    pub seed: u64,
    /// Its finished trials.
    pub trials: Vec<TrialSummary>,
    /// How many trials its config has (the sum over its stages).
    pub expected_trials: usize,
    /// The config without its seed, to check that a method's runs agree.
    config: serde_json::Value,
}

impl RunRecord {
    /// A record of finished trials (tests of the statistics).
    #[cfg(test)]
    pub(crate) fn from_trials(seed: u64, trials: Vec<TrialSummary>, expected_trials: usize) -> RunRecord {
        RunRecord {
            method: "test".into(),
            dir: PathBuf::from(format!("seed{seed}")),
            seed,
            trials,
            expected_trials,
            config: serde_json::Value::Null,
        }
    }

    /// Whether every trial of the config has finished.
    pub fn is_complete(&self) -> bool {
        self.trials.len() >= self.expected_trials
    }
}

/// Every run folder under `paths`, grouped by method (methods sorted by name, runs
/// by seed).
pub fn find_runs(paths: &[PathBuf]) -> Result<BTreeMap<String, Vec<RunRecord>>> {
    let mut dirs = Vec::new();
    for p in paths {
        if !p.is_dir() {
            bail!("{}: not a folder", p.display());
        }
        collect(p, &mut dirs)?;
    }
    // The same folder reached through two of the paths counts once.
    let mut seen = std::collections::BTreeSet::new();
    let mut methods: BTreeMap<String, Vec<RunRecord>> = BTreeMap::new();
    for dir in dirs {
        let key = std::fs::canonicalize(&dir).unwrap_or_else(|_| dir.clone());
        if !seen.insert(key) {
            continue;
        }
        let run = read_run(&dir)?;
        methods.entry(run.method.clone()).or_default().push(run);
    }
    if methods.is_empty() {
        let shown: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
        bail!(
            "no run folders (with config.toml and summary.json) under {}",
            shown.join(", ")
        );
    }
    for (method, runs) in &mut methods {
        runs.sort_by_key(|r| r.seed);
        for pair in runs.windows(2) {
            if pair[0].seed == pair[1].seed {
                bail!(
                    "method {method}: seed {} is in both {} and {}",
                    pair[0].seed,
                    pair[0].dir.display(),
                    pair[1].dir.display()
                );
            }
            if pair[0].config != pair[1].config {
                bail!(
                    "method {method}: {} and {} hold runs of different configs (apart from the seed); \
                     give them different folder names",
                    pair[0].dir.display(),
                    pair[1].dir.display()
                );
            }
        }
    }
    Ok(methods)
}

/// Whether `dir` holds a run (its `config.toml` and `summary.json`).
pub fn is_run_dir(dir: &Path) -> bool {
    dir.join("config.toml").is_file() && dir.join("summary.json").is_file()
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    if is_run_dir(dir) {
        out.push(dir.to_path_buf());
        return Ok(());
    }
    let mut children: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list the folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        })
        .collect();
    children.sort();
    for child in children {
        collect(&child, out)?;
    }
    Ok(())
}

/// `seed12` → 12.
fn seed_folder(name: &str) -> Option<u64> {
    name.strip_prefix("seed")?.parse().ok()
}

/// The method of the run in `dir` (see the module documentation).
pub fn method_of(dir: &Path) -> String {
    let name = |p: &Path| {
        std::fs::canonicalize(p)
            .unwrap_or_else(|_| p.to_path_buf())
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default()
    };
    let own = name(dir);
    if seed_folder(&own).is_some() {
        let parent = dir.join("..");
        let parent = name(&parent);
        if !parent.is_empty() {
            return parent;
        }
    }
    if let Some((stem, seed)) = own.rsplit_once("-seed")
        && seed.parse::<u64>().is_ok()
        && !stem.is_empty()
    {
        return stem.to_string();
    }
    own
}

/// A trial's JSON file (`policy.json`, `model.json`) as the boxed plugin it holds; an
/// error names the file.
pub fn load_trial_json<T: ?Sized>(path: &Path) -> Result<Box<T>>
where
    Box<T>: serde::de::DeserializeOwned,
{
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: cannot deserialise", path.display()))
}

/// Reads the run in `dir`.
pub fn read_run(dir: &Path) -> Result<RunRecord> {
    let file = dir.join("summary.json");
    let text = std::fs::read_to_string(&file).with_context(|| format!("{}: cannot read", file.display()))?;
    let summary: Summary =
        serde_json::from_str(&text).with_context(|| format!("{}: not a run summary", file.display()))?;
    // The stages themselves say how many trials they run (a preparation stage such as
    // PretrainPolicy has none and no `trials` key).
    let stages: Vec<Box<dyn ebpilco_api::Stage>> =
        serde_json::from_value(summary.config["stages"].clone())
            .with_context(|| format!("{}: the config's stages cannot be read", file.display()))?;
    let expected_trials: usize = stages.iter().map(|s| s.trials()).sum();
    let mut config = summary.config.clone();
    if let Some(obj) = config.as_object_mut() {
        obj.remove("seed");
    }
    Ok(RunRecord {
        method: method_of(dir),
        dir: dir.to_path_buf(),
        seed: summary.seed,
        trials: summary.trials,
        expected_trials,
        config,
    })
}
