//! Per-method statistics over seeds: success rate and cost percentiles per trial,
//! and the time to solve, written as `summary.json` and `summary.md`.
//!
//! Only complete runs (every trial of the config finished) enter the statistics;
//! incomplete ones are listed, never averaged with the rest.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use serde::Serialize;

use super::discover::RunRecord;
use super::percentile::Distribution;
use crate::fsutil::write_atomic;

/// How the percentiles are computed, recorded in `summary.json`.
pub const PERCENTILE_METHOD: &str =
    "linear interpolation between order statistics (numpy.percentile default)";

/// Everything `aggregate` writes to `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Aggregate {
    /// [`PERCENTILE_METHOD`].
    pub percentiles: String,
    /// One entry per method, sorted by name.
    pub methods: Vec<MethodSummary>,
}

/// The statistics of one method.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodSummary {
    /// The method's name (its folder name).
    pub method: String,
    /// Trials in each run of its config.
    pub trials_per_run: usize,
    /// Seeds of the complete runs, ascending.
    pub seeds: Vec<u64>,
    /// Runs that have not finished every trial (left out of the statistics).
    pub incomplete: Vec<IncompleteRun>,
    /// Per trial over the complete runs.
    pub per_trial: Vec<TrialStats>,
    /// Time to solve over the complete runs.
    pub time_to_solve: TimeToSolve,
    /// Per complete run, by seed.
    pub runs: Vec<RunStats>,
}

/// A run left out because it is unfinished.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IncompleteRun {
    /// Its seed.
    pub seed: u64,
    /// Trials it has finished.
    pub trials_done: usize,
    /// Its folder.
    pub dir: String,
}

/// One trial index over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialStats {
    /// Trial index (0-based, as in `trial_NNN`).
    pub trial: usize,
    /// The stage that ran it.
    pub stage: String,
    /// Runs whose trial succeeded.
    pub successes: usize,
    /// `successes / runs`.
    pub success_rate: f64,
    /// The trial's reporting cost (summed over its time steps) over the seeds.
    pub cost: Distribution,
}

/// Time to solve: wall-clock seconds over the trials up to and including the first
/// successful one, and that trial's index.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimeToSolve {
    /// Complete runs.
    pub runs: usize,
    /// Runs with a successful trial.
    pub solved: usize,
    /// Seconds to solve over the solved runs (`None` if none solved).
    pub seconds: Option<Distribution>,
    /// Index of the first successful trial over the solved runs.
    pub trial: Option<Distribution>,
}

/// One complete run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunStats {
    /// Its seed.
    pub seed: u64,
    /// Cost of its final trial.
    pub final_cost: f64,
    /// Whether its final trial succeeded.
    pub final_success: bool,
    /// Its first successful trial.
    pub first_success: Option<usize>,
    /// Seconds up to and including that trial.
    pub seconds_to_solve: Option<f64>,
    /// Seconds over all its trials.
    pub seconds: f64,
}

impl RunStats {
    /// The numbers of one complete run.
    pub fn of(run: &RunRecord) -> RunStats {
        let last = run.trials.last();
        let first = run.trials.iter().position(|t| t.success);
        RunStats {
            seed: run.seed,
            final_cost: last.map_or(f64::NAN, |t| t.cost),
            final_success: last.is_some_and(|t| t.success),
            first_success: first.map(|k| run.trials[k].trial),
            seconds_to_solve: first.map(|k| run.trials[..=k].iter().map(|t| t.seconds).sum()),
            seconds: run.trials.iter().map(|t| t.seconds).sum(),
        }
    }
}

/// The statistics of every method.
pub fn aggregate(methods: &BTreeMap<String, Vec<RunRecord>>) -> Aggregate {
    Aggregate {
        percentiles: PERCENTILE_METHOD.into(),
        methods: methods.iter().map(|(name, runs)| summarize(name, runs)).collect(),
    }
}

fn summarize(method: &str, runs: &[RunRecord]) -> MethodSummary {
    let complete: Vec<&RunRecord> = runs.iter().filter(|r| r.is_complete()).collect();
    let incomplete = runs
        .iter()
        .filter(|r| !r.is_complete())
        .map(|r| IncompleteRun {
            seed: r.seed,
            trials_done: r.trials.len(),
            dir: r.dir.display().to_string(),
        })
        .collect();
    let trials_per_run = runs.first().map_or(0, |r| r.expected_trials);
    let per_trial = (0..trials_per_run)
        .filter_map(|t| {
            let costs: Vec<f64> = complete.iter().map(|r| r.trials[t].cost).collect();
            let successes = complete.iter().filter(|r| r.trials[t].success).count();
            Some(TrialStats {
                trial: t,
                stage: complete.first()?.trials[t].stage.clone(),
                successes,
                success_rate: successes as f64 / complete.len() as f64,
                cost: Distribution::of(&costs)?,
            })
        })
        .collect();
    let run_stats: Vec<RunStats> = complete.iter().map(|r| RunStats::of(r)).collect();
    let seconds: Vec<f64> = run_stats.iter().filter_map(|r| r.seconds_to_solve).collect();
    let trial: Vec<f64> = run_stats
        .iter()
        .filter_map(|r| r.first_success.map(|t| t as f64))
        .collect();
    MethodSummary {
        method: method.to_string(),
        trials_per_run,
        seeds: complete.iter().map(|r| r.seed).collect(),
        incomplete,
        per_trial,
        time_to_solve: TimeToSolve {
            runs: complete.len(),
            solved: seconds.len(),
            seconds: Distribution::of(&seconds),
            trial: Distribution::of(&trial),
        },
        runs: run_stats,
    }
}

/// Writes `summary.json` and `summary.md` into `out` (created if needed) atomically;
/// returns the Markdown.
pub fn write(agg: &Aggregate, out: &Path) -> Result<String> {
    std::fs::create_dir_all(out)
        .map_err(|e| anyhow::anyhow!("{}: cannot create the folder: {e}", out.display()))?;
    let json = serde_json::to_string_pretty(agg)?;
    write_atomic(&out.join("summary.json"), (json + "\n").as_bytes())?;
    let md = super::markdown::render(agg);
    write_atomic(&out.join("summary.md"), md.as_bytes())?;
    Ok(md)
}
