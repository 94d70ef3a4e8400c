//! The `ebpilco` command-line tool.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use ebpilco::api::config::Overrides;
use ebpilco::apply::ApplyOptions;
use ebpilco::compare::{CompareOptions, compare};
use ebpilco::fsutil::{refuse_input, write_atomic};
use ebpilco::plan::{PlanOptions, PlanTables, plan};
use ebpilco::progress::ProgressLine;
use ebpilco::repeat::{Keep, RepeatOptions, repeat};
use ebpilco::run_folder::Start;
use ebpilco::runner::Runner;
use ebpilco::seeds::{Shard, parse_seed_list, parse_seeds};
use ebpilco::stats::{aggregate, discover};
use ebpilco::table::{Table, parse_vector};
use ebpilco::{ExperimentConfig, ModelTable, PlantTable, bench, model_io, plugins, simulation};

/// Model-based RL with Gaussian-process dynamics: EB-MC-PILCO, MC-PILCO, GP-iLQR.
#[derive(Debug, Parser)]
#[command(name = "ebpilco", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Overrides on top of a config (and its `extends` chain): `--plant`, then `--set`.
#[derive(Debug, Clone, clap::Args)]
struct ComposeArgs {
    /// Use the `[plant]` table of this config instead of the config's own (relative
    /// paths in it stay relative to that file).
    #[arg(long, value_name = "PLANT_CONFIG")]
    plant: Option<PathBuf>,
    /// Override one value, after `extends` and `--plant` (repeatable, in order). KEY is
    /// dotted, stages numbered from 1 as in `[[stages]] #4`: `stages.4.optimizer.lr=0.01`,
    /// `plant.urdf=robot.urdf`, `seed=3`. VALUE is parsed as a TOML value (number, bool,
    /// array, quoted string), else taken as a bare string. A relative path given here is
    /// relative to the working directory. `~KEY` deletes a key or table, so its
    /// default applies (`--set '~model.sod'`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

impl ComposeArgs {
    fn overrides(&self) -> Overrides {
        Overrides {
            plant: self.plant.clone(),
            set: self.set.clone(),
        }
    }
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
        /// Output CSV `t,<state names>` (default: standard output); an existing file
        /// is replaced (atomically: readers see the old file or the new one).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Validate a config and print it back resolved (after `extends`, `--plant` and
    /// `--set`) with every default filled in.
    Check {
        /// Experiment config.
        config: PathBuf,
        #[command(flatten)]
        compose: ComposeArgs,
    },
    /// List the registered plugin types for every trait.
    Plugins {
        /// Also print an example table for each.
        #[arg(long)]
        examples: bool,
    },
    /// Run an experiment: every trial of every stage, results written as each ends.
    Run {
        /// Experiment config.
        config: PathBuf,
        /// Seed (default: the config's `seed`).
        #[arg(long)]
        seed: Option<u64>,
        /// Output folder (default: runs/<config name>-seed<seed>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue an interrupted run in the output folder after its last complete trial.
        #[arg(long, conflicts_with = "overwrite")]
        resume: bool,
        /// Replace the run in the output folder (a fresh run needs an empty folder).
        #[arg(long)]
        overwrite: bool,
        /// Stop after this many trials in all (as if interrupted there).
        #[arg(long)]
        max_trials: Option<usize>,
        /// Print a line every N iterations of each solver (GP fit, iLQR, MC-PILCO
        /// steps) and every phase message, to stderr.
        #[arg(long, value_name = "N")]
        log_every: Option<usize>,
        #[command(flatten)]
        compose: ComposeArgs,
    },
    /// Run seeds of one or more configs in parallel, then aggregate them.
    ///
    /// One child process (`ebpilco run`) per seed, each into OUT/<name>/seed<N> (name:
    /// --name or the config's file stem) with its output in log.txt there; then
    /// everything under OUT is aggregated. --plant and --set apply to every seed.
    /// Finished seeds are skipped and partial ones resumed, so an interrupted repeat
    /// loses no finished trial.
    Repeat {
        /// Experiment configs (one method each, named by the file stem).
        #[arg(required = true)]
        configs: Vec<PathBuf>,
        /// Seeds: `a..=b`, `a..b` or a comma list, mixable (`1..=3,7`).
        #[arg(long)]
        seeds: String,
        /// Runs at once (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// rayon threads inside each run (RAYON_NUM_THREADS of the child).
        #[arg(long, default_value_t = 1)]
        threads_per_run: usize,
        /// Output folder.
        #[arg(long, default_value = "runs/repeat")]
        out: PathBuf,
        /// Only shard i of n (1-based, `i/n`): the seeds at positions p with p % n = i − 1.
        #[arg(long)]
        shard: Option<String>,
        /// The method's folder name under OUT (default: the config's file stem), so
        /// that variants of one config (--set, --plant) do not share a folder.
        #[arg(long)]
        name: Option<String>,
        /// What each finished seed's folder keeps: `all`, or `final` — config,
        /// summary, log, the plant's file copies, the final trial's trajectory,
        /// policy and model; no resume state (the seed re-runs to regenerate it).
        /// `final` also compacts seeds finished earlier.
        #[arg(long, value_enum, default_value_t = Keep::All)]
        keep: Keep,
        /// With `--keep final`: only these seeds (as --seeds) keep the final trial's
        /// model.json, the bulk of a compact folder (`compare` draws the trajectory
        /// figures of these seeds only). Default: every seed.
        #[arg(long)]
        models: Option<String>,
        /// Each seed's log.txt gets a line every N iterations of each solver (GP fit,
        /// iLQR, MC-PILCO steps) and every phase message, as `run --log-every N`, so a
        /// long trial shows its progress; 0: only the trial table.
        #[arg(long, value_name = "N", default_value_t = 100)]
        log_every: usize,
        #[command(flatten)]
        compose: ComposeArgs,
    },
    /// Statistics over seeds of finished runs: summary.json and summary.md.
    ///
    /// Every folder holding config.toml and summary.json under the DIRs is a run; its
    /// method is the parent folder's name for `…/<method>/seed<N>`, else its own name
    /// without a trailing `-seed<N>`. Incomplete runs are listed, not averaged.
    Aggregate {
        /// Run folders, config folders of seed folders, or repeat folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where to write summary.json and summary.md (default: the DIR, if only one
        /// is given and it is not itself a run folder).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Plots of runs (PNG): cost and success per trial, time to solve, trajectories.
    ///
    /// cost_per_trial.png, time_to_solve.png, and per run
    /// trajectory_<method>_seed<N>.png: its final trial on the plant against the
    /// model's particle prediction (from that trial's model.json and policy.json).
    Compare {
        /// Folders of runs, as for `aggregate`.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder (default: <first DIR>/compare).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Seeds whose trajectories to plot, as for `repeat --seeds` (default: all).
        #[arg(long)]
        runs: Option<String>,
        /// Particles of the model's prediction.
        #[arg(long, default_value_t = 400)]
        particles: usize,
        /// Seed of the prediction's draws (default: each run's seed).
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Replay a finished run's learned policy on its plant or another config's plant.
    Apply {
        /// A run folder written by `ebpilco run` (or `repeat`).
        run_dir: PathBuf,
        /// Config whose `[plant]` to use (default: the run's own plant).
        #[arg(long)]
        plant: Option<PathBuf>,
        /// Episodes.
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        /// Seed of the episodes (default: the run's seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Trial whose policy to replay (default: the final one).
        #[arg(long)]
        trial: Option<usize>,
        /// Override one value of the run's config for the episodes, after `--plant`
        /// (repeatable), as `run --set`: `rollout.noise_std=0` replays without
        /// measurement noise, `rollout.x0_var=0.0025` from a wider initial spread.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Initial-state std for the episodes instead of `rollout.x0_var`: one value
        /// for the positions and angles (the velocities keep the config's spread), or
        /// a comma list with one value per state.
        #[arg(long, value_delimiter = ',', value_name = "STD")]
        x0_std: Option<Vec<f64>>,
        /// Also linearise the policy's closed loop at this state (a comma list, one
        /// value per state, e.g. the goal): the eigenvalues of `A + B K` on the plant
        /// and on the trial's model, if it kept one. A modulus above 1 is a mode that
        /// grows: a balance that drifts away.
        #[arg(long, value_delimiter = ',', value_name = "STATE", allow_hyphen_values = true)]
        linearize_at: Option<Vec<f64>>,
        /// The time step at which `--linearize-at` evaluates a time-varying policy (an
        /// iLQR trial's controller; default: the trial's last step). A stationary
        /// policy, such as the RBF network, is the same at every step.
        #[arg(long, value_name = "T", requires = "linearize_at")]
        linearize_step: Option<usize>,
    },
    /// Run the config's trajectory optimiser once from the initial-state mean, on its
    /// model or on the plant itself; optionally run the plan's feedback law on the plant.
    Plan {
        /// Experiment config with `[optimizer]`, `[cost]` and `[model]` (or `--true-model`).
        config: PathBuf,
        /// Plan CSV (default: plan.csv in the working directory); the gains go beside
        /// it (`<name>-gains.csv`). Existing files of these names are replaced, so a
        /// planning loop can rerun the command (give each plan its own --out to keep it).
        #[arg(long, default_value = "plan.csv")]
        out: PathBuf,
        /// Plan on the known robot: the config's `[plant]` as a zero-variance model
        /// (`PlantModel`, Jacobians by Richardson differences).
        #[arg(long)]
        true_model: bool,
        /// Seconds planned beyond the horizon, so that the gains stay stabilising to
        /// its end (as `IlqrExploration.plan_margin`).
        #[arg(long, default_value_t = 0.0)]
        margin: f64,
        /// Run the plan's feedback law on the plant for this many episodes (initial
        /// states and measurement noise from `[rollout]`) and count `[success]`.
        #[arg(long, default_value_t = 0)]
        episodes: usize,
        /// Seed of the episodes (default: the config's seed).
        #[arg(long)]
        seed: Option<u64>,
        #[command(flatten)]
        compose: ComposeArgs,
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
        /// Where to write the fitted model (JSON); an existing file is replaced.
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
        /// Output CSV with `mean_<state>,var_<state>` per state (default: standard
        /// output); an existing file is replaced.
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
    /// One MC-PILCO optimisation step (forward + backward + Adam) per case: of the
    /// synthetic cart-pole case (400 particles × 60 steps), or of a config's first
    /// `McPilcoTrials` stage with its `[model]` fitted on N random-input transitions of
    /// its plant.
    Step {
        /// Experiment config whose MC-PILCO step to time (default: the synthetic
        /// cart-pole case, the one compared with the reference).
        config: Option<PathBuf>,
        #[command(flatten)]
        compose: ComposeArgs,
        /// Training-set sizes.
        #[arg(long, value_delimiter = ',', default_values_t = [60usize, 120, 240, 360])]
        n: Vec<usize>,
        /// Degrees of the synthetic case's polynomial kernel part, e.g. `0,2` (0 = SE
        /// kernel only, the default; one row per degree). With CONFIG its `[model]` says.
        #[arg(long, value_delimiter = ',')]
        polynomial_degree: Vec<usize>,
        /// Only with subset of data (default: exact and SoD). With CONFIG its `[model]` says.
        #[arg(long)]
        sod: bool,
        /// Thread counts (default: 1 and 2).
        #[arg(long, value_delimiter = ',', default_values_t = [1usize, 2])]
        threads: Vec<usize>,
        #[command(flatten)]
        simd: SimdArg,
        /// Timed repeats per case.
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
    /// The GP hyperparameter fit with each L-BFGS line search (Armijo, strong Wolfe)
    /// on synthetic cart-pole data: log marginal likelihood reached and fit time.
    Fit {
        /// Training-set sizes.
        #[arg(long, value_delimiter = ',', default_values_t = [60usize, 120, 240])]
        n: Vec<usize>,
        /// Degrees of the polynomial kernel part (0 = SE kernel only).
        #[arg(long, value_delimiter = ',', default_values_t = [0usize, 1, 2])]
        polynomial_degree: Vec<usize>,
        /// Timed repeats per case.
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
    /// The RBF policy's batched passes alone (forward without and with dropout,
    /// backward) over the time steps of one MC-PILCO step of the cart-pole, a tape per
    /// time step.
    Policy {
        /// Basis-function counts.
        #[arg(long, value_delimiter = ',', default_values_t = [200usize])]
        basis: Vec<usize>,
        /// Particles per time step.
        #[arg(long, default_value_t = 400)]
        particles: usize,
        /// Time steps (one tape each).
        #[arg(long, default_value_t = 60)]
        steps: usize,
        #[command(flatten)]
        simd: SimdArg,
        /// Timed repeats per case.
        #[arg(long, default_value_t = 11)]
        repeats: usize,
    },
    /// One evaluation of the Bayesian pretraining objective (value and gradient, what
    /// each L-BFGS iteration of `PretrainPolicy` costs) on synthetic cart-pole-sized
    /// demonstrations, and its two dense kernels beside nalgebra's.
    Pretrain {
        /// Demonstrated points (the cart-pole's ten 3 s trajectories: 600).
        #[arg(long, value_delimiter = ',', default_values_t = [600usize])]
        points: Vec<usize>,
        /// Basis-function counts.
        #[arg(long, value_delimiter = ',', default_values_t = [200usize])]
        basis: Vec<usize>,
        #[command(flatten)]
        simd: SimdArg,
        /// Timed repeats per case.
        #[arg(long, default_value_t = 11)]
        repeats: usize,
    },
    /// GP prediction (+ backward) per time step for the cart-pole speed-integration
    /// model on synthetic cart-pole data, and its fit time.
    Gp {
        /// Training-set sizes.
        #[arg(long, value_delimiter = ',', default_values_t = [60usize, 120, 240, 360])]
        n: Vec<usize>,
        /// Degrees of the polynomial kernel part to time, e.g. `0,2` (0 = SE kernel
        /// only, the default; each degree is one row per training-set size).
        #[arg(long, value_delimiter = ',', default_values_t = [0usize])]
        polynomial_degree: Vec<usize>,
        /// Particles per prediction.
        #[arg(long, default_value_t = 400)]
        particles: usize,
        /// Threads (particle blocks predicted in parallel).
        #[arg(long, default_value_t = 1)]
        threads: usize,
        #[command(flatten)]
        simd: SimdArg,
        /// Timed repeats per case.
        #[arg(long, default_value_t = 21)]
        repeats: usize,
    },
}

/// `--simd` of the benchmarks that time the hot loops.
#[derive(Debug, clap::Args)]
struct SimdArg {
    /// Vector instruction sets to time the hot loops with, side by side: `scalar`,
    /// `avx2`, `avx512` (comma list; one row each). Default: the widest this CPU has.
    #[arg(long, value_delimiter = ',', value_parser = parse_simd_level)]
    simd: Vec<ebpilco_api::simd::SimdLevel>,
}

impl SimdArg {
    /// The levels asked for, or the widest this CPU has.
    fn levels(&self) -> Vec<ebpilco_api::simd::SimdLevel> {
        if self.simd.is_empty() {
            vec![ebpilco_api::simd::detected()]
        } else {
            self.simd.clone()
        }
    }
}

/// A `--simd` level this CPU can run.
fn parse_simd_level(s: &str) -> std::result::Result<ebpilco_api::simd::SimdLevel, String> {
    use ebpilco_api::simd::{self, SimdLevel};
    let level =
        SimdLevel::from_name(s).ok_or_else(|| format!("expected scalar, avx2 or avx512, got `{s}`"))?;
    if level > simd::detected() {
        return Err(format!(
            "this CPU supports at most {}, not {level}",
            simd::detected()
        ));
    }
    Ok(level)
}

/// Restores the default SIGPIPE action, so `ebpilco ... | head` ends quietly like
/// any Unix tool instead of panicking on a closed stdout.
#[cfg(unix)]
fn quiet_on_broken_pipe() {
    // SAFETY: setting a signal's disposition to its default is always sound.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// The error and its causes, `outer: inner: …`, leaving out a cause whose text the
/// message before it already ends with (an I/O error names its path and its cause).
fn error_chain(err: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in err.chain() {
        let cause = cause.to_string();
        if text.is_empty() {
            text = cause;
        } else if !text.ends_with(&cause) {
            text = format!("{text}: {cause}");
        }
    }
    text
}

fn main() {
    #[cfg(unix)]
    quiet_on_broken_pipe();
    if let Err(err) = run(Cli::parse()) {
        eprintln!("error: {}", error_chain(&err));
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
        Command::Check { config, compose } => {
            let cfg = ExperimentConfig::load_with(&config, &compose.overrides())?;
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
            polynomial_degree,
            particles,
            threads,
            simd,
            repeats,
        }) => {
            if particles == 0 || threads == 0 || repeats == 0 || n.contains(&0) {
                bail!("--n, --particles, --threads and --repeats must be positive");
            }
            if let Some(d) = polynomial_degree.iter().find(|&&d| d > 2) {
                bail!("--polynomial-degree must be 0, 1 or 2, got {d}");
            }
            bench::gp_report(
                &n,
                &polynomial_degree,
                particles,
                threads,
                &simd.levels(),
                repeats,
            )?;
            Ok(())
        }
        Command::Bench(BenchCommand::Policy {
            basis,
            particles,
            steps,
            simd,
            repeats,
        }) => {
            if particles == 0 || steps == 0 || repeats == 0 || basis.contains(&0) {
                bail!("--basis, --particles, --steps and --repeats must be positive");
            }
            bench::policy_report(&basis, particles, steps, &simd.levels(), repeats)?;
            Ok(())
        }
        Command::Bench(BenchCommand::Pretrain {
            points,
            basis,
            simd,
            repeats,
        }) => {
            if repeats == 0 || points.contains(&0) || basis.contains(&0) {
                bail!("--points, --basis and --repeats must be positive");
            }
            bench::pretrain_report(&points, &basis, &simd.levels(), repeats)?;
            Ok(())
        }
        Command::Bench(BenchCommand::Fit {
            n,
            polynomial_degree,
            repeats,
        }) => {
            if repeats == 0 || n.contains(&0) {
                bail!("--n and --repeats must be positive");
            }
            if let Some(d) = polynomial_degree.iter().find(|&&d| d > 2) {
                bail!("--polynomial-degree must be 0, 1 or 2, got {d}");
            }
            bench::fit_report(&n, &polynomial_degree, repeats)?;
            Ok(())
        }
        Command::Bench(BenchCommand::Step {
            config,
            compose,
            n,
            polynomial_degree,
            sod,
            threads,
            simd,
            repeats,
        }) => {
            if repeats == 0 || n.contains(&0) || threads.contains(&0) {
                bail!("--n, --threads and --repeats must be positive");
            }
            let levels = simd.levels();
            let runs = bench::Runs {
                threads: &threads,
                simd: &levels,
                repeats,
            };
            if let Some(config) = config {
                if sod || !polynomial_degree.is_empty() {
                    bail!(
                        "--sod and --polynomial-degree describe the synthetic cart-pole case; with a CONFIG its [model] table says (e.g. --set model.polynomial_degree=2)"
                    );
                }
                let cfg = ExperimentConfig::load_with(&config, &compose.overrides())?;
                bench::step_config_report(&cfg, &config.display().to_string(), &n, &runs)?;
                return Ok(());
            }
            if compose.plant.is_some() || !compose.set.is_empty() {
                bail!("--plant and --set change a CONFIG; give one to time its step");
            }
            if let Some(d) = polynomial_degree.iter().find(|&&d| d > 2) {
                bail!("--polynomial-degree must be 0, 1 or 2, got {d}");
            }
            let degrees = if polynomial_degree.is_empty() {
                vec![0]
            } else {
                polynomial_degree
            };
            let modes: &[bool] = if sod { &[true] } else { &[false, true] };
            bench::step_report(&n, &degrees, modes, &runs)?;
            Ok(())
        }
        Command::Run {
            config,
            seed,
            out,
            resume,
            overwrite,
            max_trials,
            log_every,
            compose,
        } => run_experiment(
            &config,
            &compose.overrides(),
            seed,
            out,
            match (resume, overwrite) {
                (true, _) => Start::Resume,
                (false, true) => Start::Overwrite,
                (false, false) => Start::Fresh,
            },
            max_trials,
            log_every,
        ),
        Command::Plan {
            config,
            out,
            true_model,
            margin,
            episodes,
            seed,
            compose,
        } => {
            let tables = PlanTables::load_with(&config, &compose.overrides())?;
            let assets = tables.plant.asset_files();
            let mut inputs = vec![("CONFIG", config.as_path())];
            inputs.extend(assets.iter().map(|a| ("the plant's file", a.as_path())));
            refuse_input(&out, &inputs)?;
            refuse_input(&ebpilco::plan::gains_path(&out), &inputs)?;
            let opts = PlanOptions {
                out,
                true_model,
                margin,
                episodes,
                seed,
            };
            plan(tables, &opts).with_context(|| format!("planning with {}", config.display()))?;
            Ok(())
        }
        Command::Repeat {
            configs,
            seeds,
            jobs,
            threads_per_run,
            out,
            shard,
            name,
            keep,
            models,
            log_every,
            compose,
        } => {
            if models.is_some() && keep != Keep::Final {
                bail!(
                    "--models applies to --keep final (the compact form); with --keep all every model is kept"
                );
            }
            let opts = RepeatOptions {
                keep,
                model_seeds: models.as_deref().map(parse_seeds).transpose()?,
                configs,
                name,
                overrides: compose.overrides(),
                seeds: parse_seeds(&seeds)?,
                jobs: jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
                threads_per_run,
                out,
                shard: shard.as_deref().map(Shard::parse).transpose()?,
                log_every: (log_every > 0).then_some(log_every),
            };
            repeat(&opts)
        }
        Command::Aggregate { dirs, out } => aggregate_runs(&dirs, out),
        Command::Compare {
            dirs,
            out,
            runs,
            particles,
            seed,
        } => compare_runs(dirs, out, runs.as_deref(), particles, seed),
        Command::Apply {
            run_dir,
            plant,
            episodes,
            seed,
            trial,
            set,
            x0_std,
            linearize_at,
            linearize_step,
        } => apply_policy(ApplyOptions {
            run_dir,
            plant,
            episodes,
            seed,
            trial,
            set,
            x0_std,
            linearize_at,
            linearize_step,
        }),
        Command::Model(ModelCommand::Fit { config, data, out }) => model_fit(&config, &data, &out),
        Command::Model(ModelCommand::Predict { model, inputs, out }) => {
            model_predict(&model, &inputs, out.as_deref())
        }
    }
}

fn aggregate_runs(dirs: &[PathBuf], out: Option<PathBuf>) -> Result<()> {
    let out = match (out, dirs) {
        (Some(out), _) => out,
        (None, [dir]) if !discover::is_run_dir(dir) => dir.clone(),
        _ => {
            bail!("--out is needed with several DIRs or a single run folder (its own summary.json must stay)")
        }
    };
    if discover::is_run_dir(&out) {
        bail!(
            "--out {}: a run folder; its summary.json must not be overwritten",
            out.display()
        );
    }
    let methods = discover::find_runs(dirs)?;
    print!("{}", aggregate::write(&aggregate::aggregate(&methods), &out)?);
    println!(
        "\nsummary: {}, {}",
        out.join("summary.json").display(),
        out.join("summary.md").display()
    );
    Ok(())
}

fn compare_runs(
    dirs: Vec<PathBuf>,
    out: Option<PathBuf>,
    runs: Option<&str>,
    particles: usize,
    seed: Option<u64>,
) -> Result<()> {
    let out = out.unwrap_or_else(|| dirs[0].join("compare"));
    let runs = runs.map(|r| parse_seed_list("--runs", r)).transpose()?;
    let opts = CompareOptions {
        dirs,
        out,
        runs,
        particles,
        seed,
    };
    let (written, skipped) = compare(&opts)?;
    for s in skipped {
        println!("{s}");
    }
    for f in written {
        println!("wrote {}", f.display());
    }
    Ok(())
}

fn apply_policy(opts: ApplyOptions) -> Result<()> {
    let r = ebpilco::apply::apply(&opts)?;
    println!(
        "{}: policy of trial {} on {} for {} episode(s), seed {}",
        r.run,
        r.trial,
        r.plant.as_deref().unwrap_or("the run's own plant"),
        r.costs.len(),
        r.seed
    );
    if !r.set.is_empty() {
        println!("with --set {}", r.set.join(" --set "));
    }
    if let Some(std) = &r.x0_std {
        println!("initial-state std per state: {std:?}");
    }
    // One column per success condition: its worst deviation in the window over its
    // tolerance, so a failed episode shows which condition failed and by how much.
    println!(
        "{:>7} {:>12} {:>8} {}",
        "episode",
        "cost",
        "success",
        r.conditions
            .iter()
            .map(|c| format!("{c:>16}"))
            .collect::<String>()
    );
    for (i, ((c, s), w)) in r.costs.iter().zip(&r.successes).zip(&r.worst).enumerate() {
        println!(
            "{i:>7} {c:>12.4} {:>8} {}",
            if *s { "yes" } else { "no" },
            w.iter().map(|v| format!("{v:>16.2}")).collect::<String>()
        );
    }
    println!(
        "(condition columns: the largest deviation in the success window, as a multiple of the tolerance)"
    );
    println!(
        "success rate {}/{} = {:.2}, median cost {:.4} (the run recorded {:.4} for trial {})",
        r.successes.iter().filter(|&&s| s).count(),
        r.successes.len(),
        r.success_rate,
        r.median_cost,
        r.recorded_cost,
        r.trial
    );
    if let Some(c) = &r.closed_loop {
        let fmt = |v: &[f64]| v.iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>().join(", ");
        println!(
            "closed loop at [{}]{}: input [{}], gains [{}]",
            fmt(&c.state),
            c.step.map(|t| format!(" (time step {t})")).unwrap_or_default(),
            fmt(&c.input),
            fmt(&c.gains)
        );
        let verdict = |radius: f64| if radius > 1.0 { "grows" } else { "decays" };
        println!(
            "  eigenvalue moduli on the plant: [{}] (largest {:.4}: a deviation {})",
            fmt(&c.plant.moduli),
            c.plant.radius,
            verdict(c.plant.radius)
        );
        match &c.model {
            Some(m) => println!(
                "  eigenvalue moduli on the trial's model: [{}] (largest {:.4}: a deviation {})",
                fmt(&m.moduli),
                m.radius,
                verdict(m.radius)
            ),
            None => println!("  (the trial kept no model.json: plant only)"),
        }
    }
    println!("{}", serde_json::to_string(&r)?);
    Ok(())
}

fn simulate(config: &Path, inputs: &Path, x0: Option<&str>, out: Option<&Path>) -> Result<()> {
    let mut plant = PlantTable::load(config)?;
    if let Some(out) = out {
        let assets = plant.asset_files();
        let mut sources = vec![("CONFIG", config), ("--inputs", inputs)];
        sources.extend(assets.iter().map(|a| ("the plant's file", a.as_path())));
        refuse_input(out, &sources)?;
    }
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

fn run_experiment(
    config: &Path,
    overrides: &Overrides,
    seed: Option<u64>,
    out: Option<PathBuf>,
    start: Start,
    max_trials: Option<usize>,
    log_every: Option<usize>,
) -> Result<()> {
    let mut cfg = ExperimentConfig::load_with(config, overrides)?;
    if let Some(seed) = seed {
        cfg.seed = seed;
    }
    let stem = config
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "run".into());
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{stem}-seed{}", cfg.seed)));
    if start == Start::Overwrite
        && let Ok(dir) = std::fs::canonicalize(&out)
    {
        // --overwrite empties the folder: it must not hold what this run reads.
        let mut inputs = vec![config.to_path_buf()];
        inputs.extend(cfg.plant.asset_files());
        if let Some(inside) = inputs
            .iter()
            .find(|p| std::fs::canonicalize(p).is_ok_and(|p| p.starts_with(&dir)))
        {
            bail!(
                "--overwrite {}: the folder holds {}, which this run reads; copy it elsewhere first, or use --resume",
                out.display(),
                inside.display()
            );
        }
    }
    let seed = cfg.seed;
    let cost_name = ebpilco::api::registry::type_name_of(cfg.report_cost.as_ref()).to_string();
    let mut runner = Runner::new(cfg, &out).with_context(|| format!("checking {}", config.display()))?;
    let mut progress = ProgressLine::new();
    if let Some(n) = log_every {
        progress = progress.log_every(n);
    }
    let result = runner.run(start, max_trials, &mut progress);
    progress.finish();
    let summary = result.with_context(|| {
        format!(
            "running {} (results so far in {})",
            config.display(),
            out.display()
        )
    })?;
    println!(
        "{} seed {seed}: {} trial(s) in {}",
        config.display(),
        summary.trials.len(),
        out.display()
    );
    println!(
        "{:>5}  {:<20} {:>12} {:>8} {:>10}",
        "trial", "stage", cost_name, "success", "seconds"
    );
    for t in &summary.trials {
        println!(
            "{:>5}  {:<20} {:>12.4} {:>8} {:>10.2}",
            t.trial,
            t.stage,
            t.cost,
            if t.success { "yes" } else { "no" },
            t.seconds
        );
    }
    println!("total {:.2} s", summary.seconds);
    Ok(())
}

fn model_fit(config: &Path, data: &Path, out: &Path) -> Result<()> {
    refuse_input(out, &[("CONFIG", config), ("--data", data)])?;
    let ModelTable { plant, mut model } = ModelTable::load(config)?;
    let spec = plant.spec();
    let transitions = model_io::read_transitions(data, &spec)?;
    // A long exact fit shows its L-BFGS iterations on a terminal; its warnings (a fit
    // that may take minutes) print before the work, not after it.
    let mut progress = ProgressLine::new();
    let fitted = model.fit(&spec, &transitions, &mut progress);
    progress.finish();
    let report = fitted.with_context(|| {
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
    if let Some(out) = out {
        refuse_input(out, &[("MODEL", model_path), ("--inputs", inputs)])?;
    }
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
