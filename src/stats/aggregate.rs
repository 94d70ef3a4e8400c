//! Per-method statistics over seeds: success rate and cost percentiles per trial,
//! and the time to solve, written as `summary.json` and `summary.md`.
//!
//! Only complete runs (every trial of the config finished) enter the statistics;
//! incomplete ones are listed, never averaged with the rest.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use ebpilco_mcpilco::McPilcoTrialMetrics;
use serde::Serialize;

use super::discover::RunRecord;
use super::percentile::Distribution;
use crate::fsutil::write_atomic;
use crate::runner::TrialSummary;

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
    /// Policy-optimisation steps over the seeds (MC-PILCO trials; `None` for trials
    /// that report none).
    pub optimization_steps: Option<Distribution>,
    /// The policy's particle cost on the model before its optimisation (MC-PILCO
    /// trials): how good a start pretraining gave.
    pub initial_particle_cost: Option<Distribution>,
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
    /// Policy-optimisation steps summed over its trials (0 without MC-PILCO trials).
    pub optimization_steps: f64,
    /// Each trial's cost, success and optimisation steps, in order (the per-seed table).
    pub trials: Vec<TrialOutcome>,
}

/// One trial of one run, as the per-seed table shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialOutcome {
    /// The trial's reporting cost.
    pub cost: f64,
    /// Whether it succeeded.
    pub success: bool,
    /// Its policy-optimisation steps (MC-PILCO trials only).
    pub optimization_steps: Option<f64>,
}

impl RunStats {
    /// The numbers of one complete run.
    pub fn of(run: &RunRecord) -> RunStats {
        let last = run.trials.last();
        let first = run.trials.iter().position(|t| t.success);
        let trials: Vec<TrialOutcome> = run
            .trials
            .iter()
            .map(|t| TrialOutcome {
                cost: t.cost,
                success: t.success,
                optimization_steps: policy_search(t).map(|m| m.optimization_steps as f64),
            })
            .collect();
        RunStats {
            seed: run.seed,
            final_cost: last.map_or(f64::NAN, |t| t.cost),
            final_success: last.is_some_and(|t| t.success),
            first_success: first.map(|k| run.trials[k].trial),
            seconds_to_solve: first.map(|k| run.trials[..=k].iter().map(|t| t.seconds).sum()),
            seconds: run.trials.iter().map(|t| t.seconds).sum(),
            optimization_steps: trials.iter().filter_map(|t| t.optimization_steps).sum(),
            trials,
        }
    }
}

/// A policy-search trial's metrics, if the trial was one.
fn policy_search(trial: &TrialSummary) -> Option<McPilcoTrialMetrics> {
    trial.details.read::<McPilcoTrialMetrics>()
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
            let over_seeds = |value: fn(&McPilcoTrialMetrics) -> f64| {
                let values: Vec<f64> = complete
                    .iter()
                    .filter_map(|r| policy_search(&r.trials[t]).as_ref().map(value))
                    .collect();
                Distribution::of(&values)
            };
            Some(TrialStats {
                trial: t,
                stage: complete.first()?.trials[t].stage.clone(),
                successes,
                success_rate: successes as f64 / complete.len() as f64,
                cost: Distribution::of(&costs)?,
                optimization_steps: over_seeds(|m| m.optimization_steps as f64),
                initial_particle_cost: over_seeds(|m| m.initial_particle_cost),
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

#[cfg(test)]
mod tests {
    use super::*;
    use ebpilco_api::Details;

    fn trial(trial: usize, stage: &str, cost: f64, details: Details) -> TrialSummary {
        TrialSummary {
            trial,
            stage: stage.into(),
            cost,
            success: cost < 20.0,
            hand_over: None,
            seconds: 1.0,
            fit_seconds: 0.0,
            optimize_seconds: 1.0,
            rollout_seconds: 0.0,
            details,
            stage_model: false,
        }
    }

    fn search(steps: usize, initial: f64) -> Details {
        Details::of(&McPilcoTrialMetrics {
            optimization_steps: steps,
            initial_particle_cost: initial,
            final_particle_cost: initial / 2.0,
            final_particle_cost_std: 1.0,
            reinitializations: 0,
            reverted_to: None,
            particle_steps: None,
            backtracks: 0,
            acceptance: None,
        })
    }

    /// Optimisation steps and initial particle costs are summarised per trial over
    /// the seeds that report them, and steps summed per run; trials without them
    /// (exploration) have none, and incomplete runs do not count.
    #[test]
    fn optimisation_steps_are_summarised_per_trial_and_run() {
        let run = |seed: u64, steps: usize, initial: f64| {
            RunRecord::from_trials(
                seed,
                vec![
                    trial(
                        0,
                        "IlqrExploration",
                        50.0,
                        [("plan_cost", 5.0)].into_iter().collect(),
                    ),
                    trial(1, "McPilcoTrials", 15.0, search(steps, initial)),
                    trial(2, "McPilcoTrials", 15.0, search(604, 7.0)),
                ],
                3,
            )
        };
        let mut incomplete = run(4, 1, 1.0);
        incomplete.trials.truncate(2);
        let methods = BTreeMap::from([(
            "m".to_string(),
            vec![run(1, 600, 8.0), run(2, 1000, 40.0), run(3, 800, 9.0), incomplete],
        )]);
        let m = &aggregate(&methods).methods[0];
        assert_eq!(m.seeds, vec![1, 2, 3]);
        assert_eq!(m.per_trial[0].optimization_steps, None);
        let steps = m.per_trial[1].optimization_steps.as_ref().unwrap();
        assert_eq!(
            (steps.n, steps.median, steps.min, steps.max),
            (3, 800.0, 600.0, 1000.0)
        );
        // numpy.percentile([600, 800, 1000], 5) = 620.
        assert!((steps.p5 - 620.0).abs() < 1e-9, "{steps:?}");
        assert_eq!(m.per_trial[1].initial_particle_cost.as_ref().unwrap().median, 9.0);
        assert_eq!(m.per_trial[2].initial_particle_cost.as_ref().unwrap().median, 7.0);
        assert_eq!(m.per_trial[0].initial_particle_cost, None);
        let totals: Vec<f64> = m.runs.iter().map(|r| r.optimization_steps).collect();
        assert_eq!(totals, vec![1204.0, 1604.0, 1404.0]);
        let md = crate::stats::markdown::render(&aggregate(&methods));
        assert!(
            md.contains("| 1 | McPilcoTrials | 3/3 | 15.000 | 15.000 | 15.000 | 800 | 620–980 | 9.00 |"),
            "{md}"
        );
        assert!(
            md.contains("| 0 | IlqrExploration | 0/3 | 50.000 | 50.000 | 50.000 | – | – | – |"),
            "{md}"
        );
        assert!(md.contains("| 1 | 1404 |"), "{md}");
        assert!(md.contains("| m | 3 | 3/3 | 3 |"), "{md}");
        assert!(md.contains("| 2 | 50.0, 15.0\\* (1000), 15.0\\* (604) |"), "{md}");
        assert!(md.contains("| 4 | incomplete (2 of 3 trials) |"), "{md}");
    }
}
