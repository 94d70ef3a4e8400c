//! `ebpilco compare`: plots of one or more methods' runs (PNG, plotters).
//!
//! - `cost_per_trial.png`: per trial the median cost with its 5–95 percentile band,
//!   and below it the success rate, one colour per method;
//! - `time_to_solve.png`: per method every solved run's time to solve (with the
//!   median and the 5–95 percentile range), the unsolved runs counted in the label;
//! - `trajectory_<method>_seed<N>.png` per run: the final trial on the plant against
//!   the model's particle prediction from that trial's `model.json` and
//!   `policy.json` ([`crate::prediction`]).
//!
//! Text is drawn with an embedded DejaVu Sans through `ab_glyph`, so plotting needs
//! no system font libraries.

mod costs;
mod draw;
mod time_to_solve;
mod trajectory;

use std::path::PathBuf;

use anyhow::Result;

use crate::stats::{aggregate, discover};

/// What `compare` plots and where.
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// Folders to search for runs (as for `aggregate`).
    pub dirs: Vec<PathBuf>,
    /// Output folder of the PNGs.
    pub out: PathBuf,
    /// Seeds whose trajectories to plot (default: every run's).
    pub runs: Option<Vec<u64>>,
    /// Particles of the model's prediction.
    pub particles: usize,
    /// Seed of the prediction's draws (default: each run's seed).
    pub seed: Option<u64>,
}

/// Writes the plots; returns the files written and messages about runs skipped.
pub fn compare(opts: &CompareOptions) -> Result<(Vec<PathBuf>, Vec<String>)> {
    if opts.particles == 0 {
        anyhow::bail!("--particles must be positive");
    }
    let methods = discover::find_runs(&opts.dirs)?;
    let agg = aggregate::aggregate(&methods);
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| anyhow::anyhow!("{}: cannot create the folder: {e}", opts.out.display()))?;
    draw::register_font()?;
    let mut written = vec![
        costs::plot(&agg, &opts.out.join("cost_per_trial.png"))?,
        time_to_solve::plot(&agg, &opts.out.join("time_to_solve.png"))?,
    ];
    let mut skipped = Vec::new();
    for (m, (method, runs)) in methods.iter().enumerate() {
        for run in runs {
            if opts.runs.as_ref().is_some_and(|seeds| !seeds.contains(&run.seed)) {
                continue;
            }
            let file = opts.out.join(format!("trajectory_{method}_seed{}.png", run.seed));
            let seed = opts.seed.unwrap_or(run.seed);
            match trajectory::plot(run, m, opts.particles, seed, &file) {
                Ok(()) => written.push(file),
                Err(e) => skipped.push(format!("{method} seed {}: skipped ({e:#})", run.seed)),
            }
        }
    }
    Ok((written, skipped))
}
