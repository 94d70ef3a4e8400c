//! The `ebpilco` command-line tool.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use ebpilco::fsutil::write_atomic;
use ebpilco::table::{Table, parse_vector};
use ebpilco::{ExperimentConfig, PlantTable, bench, plugins, simulation};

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
    /// Benchmarks (medians over repeats; table first, then one JSON line per case).
    #[command(subcommand)]
    Bench(BenchCommand),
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
}

fn main() {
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
