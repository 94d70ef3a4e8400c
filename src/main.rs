//! The `ebpilco` command-line tool.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use ebpilco::fsutil::write_atomic;
use ebpilco::table::{Table, parse_vector};
use ebpilco::{ExperimentConfig, ModelTable, PlantTable, bench, model_io, plugins, simulation};

/// Model-based RL with Gaussian-process dynamics: EB-MC-PILCO, MC-PILCO, GP-iLQR.
#[derive(Debug, Parser)]
#[command(name = "ebpilco", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate the config's plant open loop under a table of inputs.
    Simulate {
        /// Experiment config; only its `[plant]` table is used.
        config: PathBuf,
        /// CSV of inputs: header = the plant's input names, one row per control step.
        #[arg(long)]
        inputs: PathBuf,
        /// Initial state as comma-separated values (default: the plant's rest state).
        #[arg(long, allow_hyphen_values = true)]
        x0: Option<String>,
        /// Output CSV `t,<state names>` (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Validate a config and print it back with every default filled in.
    Check {
        /// Experiment config.
        config: PathBuf,
    },
    /// List the registered plugin types for every trait.
    Plugins {
        /// Also print an example table for each.
        #[arg(long)]
        examples: bool,
    },
    /// Fit a dynamics model on logged transitions, or predict with a fitted one.
    #[command(subcommand)]
    Model(ModelCommand),
    /// Benchmarks (medians over repeats; table first, then one JSON line per case).
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Debug, Subcommand)]
enum ModelCommand {
    /// Fit the config's `[model]` on a transitions CSV and write the fitted model as JSON.
    Fit {
        /// Experiment config with `[model]` and `[plant]` (for the spec) tables.
        config: PathBuf,
        /// CSV: the state names, the input names, then `next_<state>` per state.
        #[arg(long)]
        data: PathBuf,
        /// Where to write the fitted model (JSON).
        #[arg(long)]
        out: PathBuf,
    },
    /// Predict the next state's mean and latent variance for each row of a CSV.
    Predict {
        /// A fitted model written by `ebpilco model fit`.
        model: PathBuf,
        /// CSV with the state and input columns.
        #[arg(long)]
        inputs: PathBuf,
        /// Output CSV with `mean_<state>,var_<state>` per state (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Wall-clock time of plant rollouts under random inputs.
    Plant {
        /// Configs whose `[plant]` tables to time.
        #[arg(required = true)]
        configs: Vec<PathBuf>,
        /// Simulated seconds per rollout.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Timed repeats per config.
        #[arg(long, default_value_t = 21)]
        repeats: usize,
        /// Seed of the random inputs.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// GP prediction (+ backward) per time step for the cart-pole speed-integration
    /// model on synthetic cart-pole data, and its fit time.
    Gp {
        /// Training-set sizes.
        #[arg(long, value_delimiter = ',', default_values_t = [60usize, 120, 240, 360])]
        n: Vec<usize>,
        /// Particles per prediction.
        #[arg(long, default_value_t = 400)]
        particles: usize,
        /// Threads (particle blocks predicted in parallel).
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Timed repeats per case.
        #[arg(long, default_value_t = 21)]
        repeats: usize,
    },
}

/// Restores the default SIGPIPE action, so `ebpilco ... | head` ends quietly like
/// any Unix tool instead of panicking on a closed stdout.
#[cfg(unix)]
fn quiet_on_broken_pipe() {
    unsafe extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    const SIGPIPE: i32 = 13;
    const SIG_DFL: usize = 0;
    // SAFETY: setting a signal's disposition to its default is always sound.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

fn main() {
    #[cfg(unix)]
    quiet_on_broken_pipe();
    if let Err(err) = run(Cli::parse()) {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate {
            config,
            inputs,
            x0,
            out,
        } => simulate(&config, &inputs, x0.as_deref(), out.as_deref()),
        Command::Check { config } => {
            let cfg = ExperimentConfig::load(&config)?;
            println!("{}", cfg.to_toml().trim_end());
            Ok(())
        }
        Command::Plugins { examples } => {
            print!("{}", plugins::listing(examples));
            Ok(())
        }
        Command::Bench(BenchCommand::Plant {
            configs,
            seconds,
            repeats,
            seed,
        }) => bench_plants(&configs, seconds, repeats, seed),
        Command::Bench(BenchCommand::Gp {
            n,
            particles,
            threads,
            repeats,
        }) => {
            if particles == 0 || threads == 0 || repeats == 0 || n.contains(&0) {
                bail!("--n, --particles, --threads and --repeats must be positive");
            }
            bench::gp_report(&n, particles, threads, repeats)?;
            Ok(())
        }
        Command::Model(ModelCommand::Fit { config, data, out }) => model_fit(&config, &data, &out),
        Command::Model(ModelCommand::Predict { model, inputs, out }) => {
            model_predict(&model, &inputs, out.as_deref())
        }
    }
}

fn simulate(config: &Path, inputs: &Path, x0: Option<&str>, out: Option<&Path>) -> Result<()> {
    let mut plant = PlantTable::load(config)?;
    let spec = plant.spec();
    let x0 = match x0 {
        Some(text) => parse_vector("--x0", text, spec.state_dim())
            .map_err(|e| anyhow::anyhow!("{e} (states: {})", spec.state_names.join(",")))?,
        None => plant.rest_state(),
    };
    let table = Table::read_with_header(inputs, &spec.input_names)?;
    let states = simulation::simulate(plant.as_mut(), &x0, &table)
        .with_context(|| format!("simulating {}", config.display()))?;
    let csv = states.to_csv();
    match out {
        Some(path) => write_atomic(path, csv.as_bytes())?,
        None => std::io::stdout().write_all(csv.as_bytes())?,
    }
    Ok(())
}

fn model_fit(config: &Path, data: &Path, out: &Path) -> Result<()> {
    let ModelTable { plant, mut model } = ModelTable::load(config)?;
    let spec = plant.spec();
    let transitions = model_io::read_transitions(data, &spec)?;
    let report = model
        .fit(&spec, &transitions, &mut ebpilco::api::observer::Silent)
        .with_context(|| {
            format!(
                "fitting the [model] of {} on {}",
                config.display(),
                data.display()
            )
        })?;
    let json = serde_json::to_string_pretty(&model)?;
    write_atomic(out, json.as_bytes())?;
    println!(
        "fitted on {} transitions from {}",
        transitions.len(),
        data.display()
    );
    for o in &report.outputs {
        println!(
            "  {}: {} of {} points, log marginal likelihood {:.4}, {} iterations, {:.3} s",
            o.name, o.points_kept, o.points, o.log_marginal_likelihood, o.iterations, o.seconds
        );
        let hyper: Vec<String> = o
            .hyperparameters
            .iter()
            .map(|(k, v)| format!("{k} = {v:.6}"))
            .collect();
        println!("    {}", hyper.join(", "));
    }
    println!("model written to {}", out.display());
    Ok(())
}

fn model_predict(model_path: &Path, inputs: &Path, out: Option<&Path>) -> Result<()> {
    let text =
        std::fs::read_to_string(model_path).with_context(|| format!("reading {}", model_path.display()))?;
    let model: Box<dyn ebpilco::api::DynamicsModel> = serde_json::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}:{}:{}: not a fitted model: {e}",
            model_path.display(),
            e.line(),
            e.column()
        )
    })?;
    let table = Table::read(inputs)?;
    let predictions = model_io::predict_table(model.as_ref(), &table, inputs)?;
    let csv = predictions.to_csv();
    match out {
        Some(path) => write_atomic(path, csv.as_bytes())?,
        None => std::io::stdout().write_all(csv.as_bytes())?,
    }
    Ok(())
}

fn bench_plants(configs: &[PathBuf], seconds: f64, repeats: usize, seed: u64) -> Result<()> {
    if !(seconds.is_finite() && seconds > 0.0) {
        bail!("--seconds must be a positive number, got {seconds}");
    }
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    println!(
        "plant rollouts: {seconds} s simulated, random inputs (seed {seed}), {repeats} repeats, {threads} cores, 1 thread"
    );
    println!(
        "{:<48} {:>8} {:>12} {:>12} {:>12}",
        "config", "type", "median ms", "min ms", "max ms"
    );
    let mut json = Vec::new();
    for config in configs {
        let mut plant = PlantTable::load(config)?;
        let kind = ebpilco::api::registry::type_name_of(plant.as_ref());
        let t = bench::bench_plant(plant.as_mut(), seconds, repeats, seed)?;
        println!(
            "{:<48} {:>8} {:>12.3} {:>12.3} {:>12.3}",
            config.display(),
            kind,
            t.median_s * 1e3,
            t.min_s * 1e3,
            t.max_s * 1e3
        );
        json.push(serde_json::json!({
            "bench": "plant", "config": config, "type": kind, "seconds": seconds,
            "seed": seed, "median_s": t.median_s, "min_s": t.min_s, "max_s": t.max_s, "repeats": t.repeats,
        }));
    }
    for j in json {
        println!("{j}");
    }
    Ok(())
}
