//! `ebpilco plan`: one trajectory optimisation from the initial-state mean — on the
//! config's model, or on the known robot itself (`--true-model`, a
//! [`PlantModel`]) — and, with `--episodes`, the plan's
//! feedback law run on the plant from noisy initial states: is the task feasible with
//! this cost, horizon and success window?

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use ebpilco_api::{Cost, DynamicsModel, Plant, RolloutSettings, TrajectoryOptimizer};
use ebpilco_plants::PlantModel;
use ebpilco_policies::TimeVaryingLinear;
use serde::Deserialize;

use crate::episodes::Episodes;
use crate::fsutil::write_atomic;
use crate::success::SuccessCriterion;
use crate::table::Table;

/// The tables `ebpilco plan` uses; the other tables of an experiment file are
/// ignored, so a plan runs from any experiment config.
#[derive(Debug, Deserialize)]
pub struct PlanTables {
    /// The config's seed: the default seed of the episodes.
    #[serde(default)]
    pub seed: Option<u64>,
    /// The robot (its spec; with `--true-model` also the model; with `--episodes`
    /// the system the plan is run on).
    pub plant: Box<dyn Plant>,
    /// The model to plan on (unless `--true-model`).
    #[serde(default)]
    pub model: Option<Box<dyn DynamicsModel>>,
    /// The trajectory optimiser.
    pub optimizer: Option<Box<dyn TrajectoryOptimizer>>,
    /// The cost it minimises.
    pub cost: Option<Box<dyn Cost>>,
    /// Horizon, noise and initial-state spread.
    #[serde(default)]
    pub rollout: RolloutSettings,
    /// Whether the plan (and each episode) solves the task.
    #[serde(default)]
    pub success: Option<SuccessCriterion>,
    /// The cost episodes are scored with.
    #[serde(default)]
    pub report_cost: Option<Box<dyn Cost>>,
}

impl PlanTables {
    /// Loads the plan's tables of the config at `path` (with its `extends` chain) and
    /// the command line's `--plant`/`--set` overrides.
    pub fn load_with(path: &Path, overrides: &ebpilco_api::config::Overrides) -> Result<Self> {
        Ok(ebpilco_api::config::load_with(path, overrides)?)
    }
}

/// What to plan and how to check it.
#[derive(Debug, Clone)]
pub struct PlanOptions {
    /// Plan CSV; the gains go beside it (`<name>-gains.csv`).
    pub out: PathBuf,
    /// Plan on the plant itself instead of the `[model]`.
    pub true_model: bool,
    /// Seconds planned beyond the horizon (the episodes use the first `horizon`).
    pub margin: f64,
    /// Episodes of the plan's feedback law on the plant (0: none).
    pub episodes: usize,
    /// Seed of the episodes' initial states and measurement noise (default: the
    /// config's seed, else 1).
    pub seed: Option<u64>,
}

/// What the episodes gave.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeReport {
    /// Episodes that met `[success]`.
    pub successes: usize,
    /// Episodes run.
    pub episodes: usize,
    /// Mean summed report cost (NaN without `[report_cost]`).
    pub mean_cost: f64,
}

/// Plans, writes the plan and its gains, prints a summary, and runs the episodes.
pub fn plan(mut cfg: PlanTables, opts: &PlanOptions) -> Result<Option<EpisodeReport>> {
    let spec = cfg.plant.spec();
    if let Some(s) = &mut cfg.success {
        s.bind(&spec)?;
    }
    if let Some(c) = &mut cfg.report_cost {
        c.bind(&spec).context("[report_cost]")?;
    }
    let (Some(optimizer), Some(cost)) = (&cfg.optimizer, &mut cfg.cost) else {
        bail!("plan needs [optimizer] and [cost] tables");
    };
    cost.bind(&spec).context("[cost]")?;
    let model: Box<dyn DynamicsModel> = if opts.true_model {
        Box::new(PlantModel::new(cfg.plant.clone()))
    } else {
        match &cfg.model {
            Some(m) if m.spec().is_some() => m.clone(),
            Some(_) => bail!(
                "the [model] has not been fitted; plan on a known model (e.g. type = \"CartPoleOde\"), \
                 or on the plant itself with --true-model"
            ),
            None => bail!("plan needs a [model] table, or --true-model to plan on the plant itself"),
        }
    };
    if !(opts.margin.is_finite() && opts.margin >= 0.0) {
        bail!(
            "--margin must be a non-negative number of seconds, got {}",
            opts.margin
        );
    }
    let steps = cfg.rollout.check(spec.dt, spec.state_dim())?;
    // Before the optimisation, which can take minutes: where its result goes.
    crate::fsutil::check_output_folder(&opts.out)?;
    crate::fsutil::check_output_folder(&gains_path(&opts.out))?;
    let plan_steps = steps + (opts.margin / spec.dt).round() as usize;
    let x0 = cfg.rollout.mean(&cfg.plant.rest_state());
    let start = std::time::Instant::now();
    let plan = optimizer.optimize(
        model.as_ref(),
        cost.as_ref(),
        &x0,
        plan_steps,
        None,
        &mut ebpilco_api::observer::Silent,
    )?;
    let seconds = start.elapsed().as_secs_f64();
    write_plan(&plan, &spec, &opts.out)?;
    let horizon_states = &plan.states[..=steps];
    let verdict = match &cfg.success {
        Some(s) if s.evaluate(horizon_states, spec.dt) => "meets [success]",
        Some(_) => "does not meet [success]",
        None => "not checked (no [success])",
    };
    println!(
        "{} iterations ({}), {seconds:.3} s; nominal trajectory {verdict}",
        plan.iterations(),
        plan.stop,
    );
    println!(
        "plan: {}, gains: {}",
        opts.out.display(),
        gains_path(&opts.out).display()
    );
    println!("cost: {}", plan.cost());
    if opts.episodes == 0 {
        return Ok(None);
    }
    let Some(success) = &cfg.success else {
        bail!("--episodes needs a [success] table to count successes");
    };
    let policy = TimeVaryingLinear::from_plan(&plan, &spec.input_bounds, optimizer.squashes())?;
    let mut plant = cfg.plant.clone();
    let seed = opts.seed.or(cfg.seed).unwrap_or(1);
    let episodes = Episodes {
        x_mean: &x0,
        settings: &cfg.rollout,
        steps,
        seed,
        success,
        report_cost: cfg.report_cost.as_deref(),
        x0_std: None,
    }
    .run(plant.as_mut(), &policy, opts.episodes)?;
    let successes = episodes.iter().filter(|e| e.success).count();
    let report = EpisodeReport {
        successes,
        episodes: opts.episodes,
        // NaN without a report cost: each episode's cost is then NaN.
        mean_cost: episodes.iter().map(|e| e.cost).sum::<f64>() / opts.episodes as f64,
    };
    println!(
        "feedback law on the plant: {}/{} episodes meet [success] (x0 variance {}, noise std {}, seed {}); mean report cost {:.4}",
        report.successes, report.episodes, cfg.rollout.x0_var, cfg.rollout.noise_std, seed, report.mean_cost
    );
    Ok(Some(report))
}

fn write_plan(plan: &ebpilco_api::Plan, spec: &ebpilco_api::SystemSpec, out: &Path) -> Result<()> {
    let time = |t: usize| (t as f64 * spec.dt * 1e9).round() / 1e9;
    let mut header = vec!["t".to_string()];
    header.extend(spec.state_names.iter().cloned());
    header.extend(spec.input_names.iter().cloned());
    // The final state has no input: blank cells.
    let blank = vec![f64::NAN; spec.input_dim()];
    let rows = (0..plan.states.len())
        .map(|t| {
            let mut row = vec![time(t)];
            row.extend(&plan.states[t]);
            row.extend(plan.inputs.get(t).unwrap_or(&blank));
            row
        })
        .collect();
    write_atomic(out, Table { header, rows }.to_csv().as_bytes())?;
    let mut gheader = vec!["t".to_string()];
    for u in &spec.input_names {
        gheader.push(format!("k_{u}"));
        gheader.extend(spec.state_names.iter().map(|x| format!("K_{u}_{x}")));
    }
    let nx = spec.state_dim();
    let rows = (0..plan.steps())
        .map(|t| {
            let mut row = vec![time(t)];
            for i in 0..spec.input_dim() {
                row.push(plan.feedforward[t][i]);
                row.extend(&plan.gains[t][i * nx..(i + 1) * nx]);
            }
            row
        })
        .collect();
    let table = Table {
        header: gheader,
        rows,
    };
    write_atomic(&gains_path(out), table.to_csv().as_bytes())?;
    Ok(())
}

/// `plan.csv` → `plan-gains.csv`.
pub fn gains_path(plan: &Path) -> PathBuf {
    let stem = plan
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "plan".into());
    plan.with_file_name(format!("{stem}-gains.csv"))
}
