//! An experiment over a range of seeds: per seed the final trial's cost and success,
//! the first successful trial and the run's time, then how many final trials succeed.
//!
//! ```text
//! cargo run --release --example seeds -- models/cartpole/gp-ilqr.toml 1 10
//! cargo run --release --example seeds -- models/cartpole/mc-pilco.toml 1 5
//! ```
//! Runs go to `runs/<config name>-seeds/seed<N>`.

use std::path::PathBuf;

use ebpilco::ExperimentConfig;
use ebpilco::api::observer::Silent;
use ebpilco::run_folder::Start;
use ebpilco::runner::Runner;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let config = PathBuf::from(args.get(1).map_or("models/cartpole/gp-ilqr.toml", String::as_str));
    let first: u64 = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let last: u64 = args.get(3).map_or(Ok(10), |s| s.parse())?;
    let mut successes = 0;
    println!(
        "{:>4}  {:>10}  {:>8}  {:>22}  {:>9}",
        "seed", "final cost", "success", "first successful trial", "seconds"
    );
    for seed in first..=last {
        let mut cfg = ExperimentConfig::load(&config)?;
        cfg.seed = seed;
        let stem = config
            .file_stem()
            .map_or("run".into(), |s| s.to_string_lossy().to_string());
        let out = PathBuf::from("runs")
            .join(format!("{stem}-seeds"))
            .join(format!("seed{seed}"));
        let summary = Runner::new(cfg, &out)?.run(Start::Overwrite, None, &mut Silent)?;
        let last_trial = summary.trials.last().expect("at least one trial");
        let first_success = summary
            .trials
            .iter()
            .find(|t| t.success)
            .map(|t| t.trial.to_string());
        successes += usize::from(last_trial.success);
        println!(
            "{seed:>4}  {:>10.3}  {:>8}  {:>22}  {:>9.1}",
            last_trial.cost,
            if last_trial.success { "yes" } else { "no" },
            first_success.unwrap_or_else(|| "-".into()),
            summary.seconds
        );
    }
    println!(
        "final trial succeeded for {successes} of {} seeds",
        last - first + 1
    );
    Ok(())
}
