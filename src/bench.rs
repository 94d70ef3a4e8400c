//! Benchmarks behind `ebpilco bench`: medians over repeats, machine stated by the
//! caller, human table first and one JSON object per case for scripts.

mod fit;
mod policy;
mod pretrain;

pub use fit::{FitBenchRow, fit_report};
pub use policy::{PolicyBenchRow, policy_report};
pub use pretrain::{PretrainBenchRow, pretrain_report};

use std::time::Instant;

use ebpilco_api::simd::SimdLevel;
use ebpilco_api::{Bounds, Error, Plant, rollout};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Timing of one benchmark case.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    /// Median wall-clock seconds.
    pub median_s: f64,
    /// Fastest repeat, seconds.
    pub min_s: f64,
    /// Slowest repeat, seconds.
    pub max_s: f64,
    /// Number of timed repeats.
    pub repeats: usize,
}

/// Runs `f` once to warm up, then `repeats` times, and reports the spread.
pub fn time_repeats(repeats: usize, mut f: impl FnMut()) -> Timing {
    f();
    let mut times: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    Timing {
        median_s: times[times.len() / 2],
        min_s: times[0],
        max_s: times[times.len() - 1],
        repeats: times.len(),
    }
}

/// Times rollouts of `seconds` of simulated time from the rest state under seeded
/// uniform random inputs within the bounds (the same sequence every repeat).
pub fn bench_plant(plant: &mut dyn Plant, seconds: f64, repeats: usize, seed: u64) -> Result<Timing, Error> {
    let spec = plant.spec();
    let steps = (seconds / spec.dt).round() as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let inputs: Vec<Vec<f64>> = (0..steps)
        .map(|_| Bounds::uniform_input(&spec.input_bounds, &mut rng))
        .collect();
    let x0 = plant.rest_state();
    rollout(plant, &x0, &inputs)?; // surface errors before timing
    Ok(time_repeats(repeats, || {
        std::hint::black_box(rollout(plant, &x0, &inputs).expect("checked above"));
    }))
}

/// One row of `ebpilco bench gp`.
#[derive(Debug, Clone, Serialize)]
pub struct GpBenchRow {
    /// Training points per GP.
    pub n: usize,
    /// Degree of the polynomial kernel part (0 = SE kernel only).
    pub polynomial_degree: usize,
    /// Particles per prediction.
    pub particles: usize,
    /// Threads.
    pub threads: usize,
    /// The vector instruction set the hot loops used (`scalar`, `avx2`, `avx512`).
    pub simd: &'static str,
    /// Median seconds of one batched prediction (both GPs, mean and variance).
    pub predict_s: f64,
    /// Median seconds of prediction plus backward pass.
    pub predict_backward_s: f64,
    /// Median seconds of the dominant products alone: `K* Γ⁻¹` for both GPs.
    pub gemm_s: f64,
    /// GFLOP/s of those products.
    pub gflops: f64,
    /// `predict_backward_s / gemm_s`.
    pub ratio: f64,
    /// Median seconds of fitting both GPs (L-BFGS, default settings).
    pub fit_s: f64,
}

/// Runs `ebpilco bench gp` and prints its table and JSON lines: for every training-set
/// size in `ns`, one row per polynomial degree in `degrees` (0 = SE kernel only), so
/// kernels are compared in the same run, and one per level in `simd`.
pub fn gp_report(
    ns: &[usize],
    degrees: &[usize],
    particles: usize,
    threads: usize,
    simd: &[SimdLevel],
    repeats: usize,
) -> Result<Vec<GpBenchRow>, Error> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::invalid("--threads", e.to_string()))?;
    println!(
        "GP speed-integration model of the cart-pole (2 GPs, SE-ARD + polynomial part of degree P, 6 features), \
         {particles} particles, {threads} thread(s), {repeats} repeats, medians\n{}",
        hardware_line()
    );
    println!(
        "{:>5} {:>2} {:>7} {:>12} {:>16} {:>12} {:>8} {:>8} {:>10}",
        "N", "P", "simd", "predict ms", "pred+back ms", "K*Γ⁻¹ ms", "GFLOP/s", "ratio", "fit s"
    );
    let mut rows = Vec::new();
    for &n in ns {
        for &degree in degrees {
            for &level in simd {
                ebpilco_api::simd::set_max_level(level);
                rows.push(gp_case(n, degree, particles, threads, repeats, &pool)?);
            }
        }
    }
    ebpilco_api::simd::set_max_level(SimdLevel::Avx512);
    for row in &rows {
        println!("{}", serde_json::to_string(row).expect("plain numbers"));
    }
    Ok(rows)
}

/// One row of [`gp_report`].
fn gp_case(
    n: usize,
    degree: usize,
    particles: usize,
    threads: usize,
    repeats: usize,
    pool: &rayon::ThreadPool,
) -> Result<GpBenchRow, Error> {
    use ebpilco_api::DynamicsModel;
    use ebpilco_api::observer::Silent;
    use rayon::prelude::*;

    let config = ebpilco_gp::GpConfig {
        polynomial_degree: degree,
        ..Default::default()
    };
    config.check()?;
    let (spec, data) = synthetic_cartpole(n)?;
    let mut model = ebpilco_gp::SpeedIntegrationGp::new(config.clone())?;
    let fit = time_repeats(repeats.clamp(1, 3), || {
        let mut m = ebpilco_gp::SpeedIntegrationGp::new(config.clone()).expect("checked above");
        m.fit(&spec, &data, &mut Silent).expect("fit on synthetic data");
    });
    model.fit(&spec, &data, &mut Silent)?;
    // Particles around the data, as in a rollout.
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (nx, nu) = (spec.state_dim(), spec.input_dim());
    let (mut x, mut u) = (
        Vec::with_capacity(particles * nx),
        Vec::with_capacity(particles * nu),
    );
    for _ in 0..particles {
        let i = rng.random_range(0..data.len());
        x.extend(data.states[i].iter().map(|v| v + rng.random_range(-0.05..0.05)));
        u.extend(data.inputs[i].iter().copied());
    }
    let block = particles.div_ceil(threads);
    let chunks: Vec<(usize, usize)> = (0..particles)
        .step_by(block)
        .map(|s| (s, (s + block).min(particles)))
        .collect();
    let mut tapes: Vec<_> = chunks
        .iter()
        .map(|(s, e)| model.new_tape(e - s))
        .collect::<Result<_, _>>()?;
    let mut outs: Vec<_> = chunks.iter().map(|(s, e)| vec![0.0; (e - s) * nx]).collect();
    let run = |tapes: &mut Vec<ebpilco_api::Tape>, outs: &mut Vec<Vec<f64>>, backward: bool| {
        pool.install(|| {
            tapes
                .par_iter_mut()
                .zip(outs.par_iter_mut())
                .zip(chunks.par_iter())
                .for_each(|((tape, out), &(s, e))| {
                    let rows = e - s;
                    let (mut mean, mut var) = (vec![0.0; rows * nx], vec![0.0; rows * nx]);
                    model
                        .predict(&x[s * nx..e * nx], &u[s * nu..e * nu], tape, &mut mean, &mut var)
                        .expect("predict");
                    if backward {
                        let (mut dx, mut du) = (vec![0.0; rows * nx], vec![0.0; rows * nu]);
                        model
                            .backward(tape, &mean, &var, &mut dx, &mut du)
                            .expect("backward");
                        out.copy_from_slice(&dx);
                    } else {
                        out.copy_from_slice(&mean);
                    }
                })
        })
    };
    let predict = time_repeats(repeats, || run(&mut tapes, &mut outs, false));
    let predict_backward = time_repeats(repeats, || run(&mut tapes, &mut outs, true));
    // The dominant products alone, blocked the same way.
    let gamma_inv = faer::Mat::<f64>::from_fn(n, n, |i, j| 1.0 / (1.0 + (i as f64 - j as f64).abs()));
    let kstar: Vec<faer::Mat<f64>> = chunks
        .iter()
        .map(|(s, e)| faer::Mat::from_fn(e - s, n, |i, j| ((i + j) % 7) as f64))
        .collect();
    let mut dst: Vec<faer::Mat<f64>> = chunks.iter().map(|(s, e)| faer::Mat::zeros(e - s, n)).collect();
    let gemm = time_repeats(repeats, || {
        pool.install(|| {
            dst.par_iter_mut().zip(kstar.par_iter()).for_each(|(d, k)| {
                for _ in 0..2 {
                    ebpilco_gp::linalg::matmul(d.as_mut(), k.as_ref(), gamma_inv.as_ref());
                }
            })
        })
    });
    let flops = 2.0 * 2.0 * (particles * n * n) as f64;
    let row = GpBenchRow {
        n,
        polynomial_degree: degree,
        particles,
        threads,
        simd: ebpilco_api::simd::active().name(),
        predict_s: predict.median_s,
        predict_backward_s: predict_backward.median_s,
        gemm_s: gemm.median_s,
        gflops: flops / gemm.median_s / 1e9,
        ratio: predict_backward.median_s / gemm.median_s,
        fit_s: fit.median_s,
    };
    println!(
        "{:>5} {:>2} {:>7} {:>12.3} {:>16.3} {:>12.3} {:>8.1} {:>8.2} {:>10.3}",
        n,
        degree,
        row.simd,
        row.predict_s * 1e3,
        row.predict_backward_s * 1e3,
        row.gemm_s * 1e3,
        row.gflops,
        row.ratio,
        row.fit_s
    );
    Ok(row)
}

/// One row of `ebpilco bench step`.
#[derive(Debug, Clone, Serialize)]
pub struct StepBenchRow {
    /// Training points offered to each GP.
    pub n: usize,
    /// Degree of the GP kernels' polynomial part (0: SE only); `None` for a config's model.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub polynomial_degree: Option<usize>,
    /// Points kept per GP (fewer with subset of data).
    pub kept: Vec<usize>,
    /// Subset of data on or off (a config's model: whether its `[model]` has `sod`).
    pub sod: bool,
    /// Threads (particle blocks in parallel).
    pub threads: usize,
    /// The vector instruction set the hot loops used (`scalar`, `avx2`, `avx512`).
    pub simd: &'static str,
    /// Median seconds of one optimisation step (forward + backward + Adam).
    pub step_s: f64,
    /// Median seconds of the dominant products alone over the rollout (every GP's
    /// `K*Γ⁻¹`, particles × kept points times kept × kept, T − 1 steps).
    pub gemm_s: f64,
}

/// What one timed MC-PILCO step works on: a fitted model, a policy, a cost, the
/// particles, the simulated steps and the initial-state distribution.
struct StepCase<'a> {
    model: &'a dyn ebpilco_api::DynamicsModel,
    policy: &'a dyn ebpilco_api::Policy,
    cost: &'a dyn ebpilco_api::Cost,
    particles: usize,
    steps: usize,
    dropout: f64,
    x0_mean: &'a [f64],
    x0_std: &'a [f64],
}

/// Times one step of `case` per thread count in `threads`, and the products alone,
/// pushing one row per thread count (labelled `n`, `degree`, `kept`, `sod`).
fn time_step_case(
    case: &StepCase<'_>,
    label: (usize, Option<usize>, &[usize], bool),
    runs: &Runs<'_>,
    rows: &mut Vec<StepBenchRow>,
) -> Result<(), Error> {
    let (n, degree, kept, sod) = label;
    let repeats = runs.repeats;
    for (&t, &level) in runs.cases() {
        ebpilco_api::simd::set_max_level(level);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map_err(|e| Error::invalid("--threads", e.to_string()))?;
        let mut step =
            ebpilco_mcpilco::ParallelStep::new(case.model, case.policy, case.particles, case.steps, t)?;
        let mut theta = case.policy.parameters();
        let mut adam = ebpilco_api::optim::Adam::new(theta.len(), 0.01);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut grad = vec![0.0; theta.len()];
        let sim = ebpilco_api::particles::Simulation {
            model: case.model,
            policy: case.policy,
            cost: Some(case.cost),
            x0_mean: case.x0_mean,
            x0_std: case.x0_std,
        };
        let mut failed = None;
        let timing = time_repeats(repeats, || {
            if let Err(e) = pool.install(|| step.value_and_gradient(&sim, case.dropout, &mut rng, &mut grad))
            {
                failed.get_or_insert(e);
            }
            adam.step(&mut theta, &grad);
        });
        if let Some(e) = failed {
            return Err(e);
        }
        let gemm = time_repeats(repeats.min(5), || {
            for &k in kept {
                let g = faer::Mat::<f64>::from_fn(k, k, |i, j| 1.0 / (1.0 + (i as f64 - j as f64).abs()));
                let a = faer::Mat::<f64>::from_fn(case.particles, k, |i, j| ((i + j) % 7) as f64);
                let mut c = faer::Mat::<f64>::zeros(case.particles, k);
                for _ in 1..case.steps {
                    ebpilco_gp::linalg::matmul(c.as_mut(), a.as_ref(), g.as_ref());
                }
            }
        });
        let row = StepBenchRow {
            n,
            polynomial_degree: degree,
            kept: kept.to_vec(),
            sod,
            threads: t,
            simd: level.name(),
            step_s: timing.median_s,
            gemm_s: gemm.median_s,
        };
        println!(
            "{:>5} {:>2} {:>5} {:>12} {:>8} {:>7} {:>10.4} {:>14.4} {:>7.2}",
            n,
            degree.map_or("-".to_string(), |d| d.to_string()),
            if sod { "yes" } else { "no" },
            format!("{kept:?}"),
            t,
            level.name(),
            row.step_s,
            row.gemm_s,
            row.step_s / row.gemm_s
        );
        rows.push(row);
    }
    ebpilco_api::simd::set_max_level(SimdLevel::Avx512);
    Ok(())
}

/// The table's header line of `ebpilco bench step`.
fn print_step_header() {
    println!(
        "{:>5} {:>2} {:>5} {:>12} {:>8} {:>7} {:>10} {:>14} {:>7}",
        "N", "P", "SoD", "kept", "threads", "simd", "step s", "K*Γ⁻¹ alone s", "ratio"
    );
}

/// How each case of `bench step` is run: at each thread count, at each vector
/// instruction set level, `repeats` timed repeats.
pub struct Runs<'a> {
    /// Thread counts.
    pub threads: &'a [usize],
    /// Levels the hot loops may use (each at most what the CPU supports).
    pub simd: &'a [SimdLevel],
    /// Timed repeats per case.
    pub repeats: usize,
}

impl Runs<'_> {
    fn cases(&self) -> impl Iterator<Item = (&usize, &SimdLevel)> {
        self.threads
            .iter()
            .flat_map(|t| self.simd.iter().map(move |l| (t, l)))
    }
}

/// The CPU's model name (from `/proc/cpuinfo` on Linux) and the widest vector
/// instruction set the kernels can use on it: the hardware line of every benchmark.
pub fn hardware_line() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    format!(
        "CPU: {model}, {cores} cores, widest SIMD {}",
        ebpilco_api::simd::detected()
    )
}

/// Runs `ebpilco bench step`: one MC-PILCO optimisation step (400 particles, 60 steps,
/// both GPs of the cart-pole speed-integration model with an SE kernel plus a
/// polynomial part of each degree in `degrees`, RBF policy with 200 basis functions,
/// the reference's dropout 0.25) per case.
pub fn step_report(
    ns: &[usize],
    degrees: &[usize],
    sod: &[bool],
    runs: &Runs<'_>,
) -> Result<Vec<StepBenchRow>, Error> {
    use ebpilco_api::Policy;
    use ebpilco_api::observer::Silent;

    println!(
        "MC-PILCO optimisation step: 400 particles × 60 steps, cart-pole speed-integration GP (SE + polynomial part of degree P), RBF policy (200), {} repeats, medians\n{}",
        runs.repeats,
        hardware_line()
    );
    print_step_header();
    // The cart-pole MC-PILCO config's cost (θ and p, lengthscales 3 rad and 1 m).
    let mut cost: Box<dyn ebpilco_api::Cost> = serde_json::from_str(
        r#"{"type":"SaturatingCost","entries":[2,0],"target":[3.141592653589793,0.0],"lengthscales":[3.0,1.0],"absolute":[true,false]}"#,
    )
    .expect("a registered cost with valid settings");
    cost.bind(&ebpilco_api::Plant::spec(&ebpilco_plants::CartPoleOde::default()))?;
    let mut rows = Vec::new();
    for &n in ns {
        for &degree in degrees {
            for &with_sod in sod {
                let (spec, data) = synthetic_cartpole(n)?;
                let config = ebpilco_gp::GpConfig {
                    polynomial_degree: degree,
                    sod: with_sod.then(ebpilco_gp::Sod::default),
                    ..Default::default()
                };
                config.check()?;
                let mut model = ebpilco_gp::SpeedIntegrationGp::new(config)?;
                let report = ebpilco_api::DynamicsModel::fit(&mut model, &spec, &data, &mut Silent)?;
                let kept: Vec<usize> = report.outputs.iter().map(|o| o.points_kept).collect();
                let mut policy = ebpilco_policies::RbfPolicy::default();
                policy.initialize(&spec, &mut ChaCha8Rng::seed_from_u64(1))?;
                let case = StepCase {
                    model: &model,
                    policy: &policy,
                    cost: cost.as_ref(),
                    particles: 400,
                    steps: 60,
                    dropout: 0.25,
                    x0_mean: &[0.0; 4],
                    x0_std: &[1e-4f64.sqrt(); 4],
                };
                time_step_case(&case, (n, Some(degree), &kept, with_sod), runs, &mut rows)?;
            }
        }
    }
    for row in &rows {
        println!("{}", serde_json::to_string(row).expect("plain numbers"));
    }
    Ok(rows)
}

/// Runs `ebpilco bench step CONFIG`: one MC-PILCO optimisation step of the config's
/// first `McPilcoTrials` stage — its particles, cost, initial dropout and simulated
/// steps (the horizon plus its `particle_margin`) — with the stage's `[stages.model]`,
/// or else the config's `[model]`, fitted on `n` transitions of random-input rollouts
/// of its plant (inputs uniform in the bounds, a rollout per horizon, measurement noise
/// and initial spread from `[rollout]`) and its `[policy]` initialised from the
/// config's seed.
pub fn step_config_report(
    cfg: &crate::experiment::ExperimentConfig,
    source: &str,
    ns: &[usize],
    runs: &Runs<'_>,
) -> Result<Vec<StepBenchRow>, Error> {
    use ebpilco_api::observer::Silent;

    let stage = cfg
        .stages
        .iter()
        .enumerate()
        .find_map(|(i, s)| {
            let v = serde_json::to_value(s).ok()?;
            (v.get("type")?.as_str()? == "McPilcoTrials").then_some((i, v))
        })
        .ok_or_else(|| Error::invalid(source, "has no McPilcoTrials stage whose step to time"))?;
    let (index, mut table) = stage;
    if let Some(map) = table.as_object_mut() {
        map.remove("type");
    }
    let mut stage: ebpilco_mcpilco::McPilcoTrials = serde_json::from_value(table)
        .map_err(|e| Error::invalid(format!("[[stages]] #{}", index + 1), e.to_string()))?;
    let mut plant = cfg.plant.clone_plant();
    let spec = plant.spec();
    ebpilco_api::Stage::bind(&mut stage, &spec)?;
    // The stage's own model when it has one (`[stages.model]`), else `[model]`.
    let model_table = stage
        .model
        .as_ref()
        .or(cfg.model.as_ref())
        .ok_or_else(|| Error::invalid(source, "has no [model] to fit"))?;
    let policy_table = cfg
        .policy
        .as_ref()
        .ok_or_else(|| Error::invalid(source, "has no [policy] to optimise"))?;
    let horizon = (cfg.rollout.horizon / spec.dt).round() as usize;
    let steps = horizon + (stage.particle_margin / spec.dt).round() as usize;
    let x0_mean = cfg.rollout.mean(&plant.rest_state());
    let x0_std = cfg.rollout.x0_var.stds(x0_mean.len())?;
    let mut policy = policy_table.clone_policy();
    policy.initialize(&spec, &mut ChaCha8Rng::seed_from_u64(cfg.seed))?;
    let particles = stage.optimizer.particles;
    println!(
        "MC-PILCO optimisation step of {source} ([[stages]] #{}): {particles} particles × {steps} steps, its [model] fitted on N random-input transitions, its [policy], {} repeats, medians\n{}",
        index + 1,
        runs.repeats,
        hardware_line()
    );
    print_step_header();
    let x0_scalar = x0_std.iter().copied().fold(0.0, f64::max);
    let mut rows = Vec::new();
    for &n in ns {
        let data = crate::synthetic::random_transitions(
            plant.as_mut(),
            n,
            horizon,
            cfg.rollout.noise_std,
            x0_scalar,
            cfg.seed,
        )?;
        let mut model = model_table.clone_model();
        let report = model.fit(&spec, &data, &mut Silent)?;
        let kept: Vec<usize> = report.outputs.iter().map(|o| o.points_kept).collect();
        let sod = serde_json::to_value(model_table)
            .ok()
            .and_then(|v| v.get("sod").map(|s| !s.is_null()))
            .unwrap_or(false);
        let case = StepCase {
            model: model.as_ref(),
            policy: policy.as_ref(),
            cost: stage.cost.as_ref(),
            particles,
            steps,
            dropout: stage.optimizer.dropout,
            x0_mean: &x0_mean,
            x0_std: &x0_std,
        };
        time_step_case(&case, (n, None, &kept, sod), runs, &mut rows)?;
    }
    for row in &rows {
        println!("{}", serde_json::to_string(row).expect("plain numbers"));
    }
    Ok(rows)
}

/// `n` transitions of random-input cart-pole rollouts (3 s each, noise std 0.01,
/// seed 1): the synthetic data every GP benchmark fits on, with the plant's spec.
fn synthetic_cartpole(n: usize) -> ebpilco_api::Result<(ebpilco_api::SystemSpec, ebpilco_api::Transitions)> {
    let mut plant = ebpilco_plants::CartPoleOde::default();
    let data = crate::synthetic::random_transitions(&mut plant, n, 60, 0.01, 0.01, 1)?;
    Ok((ebpilco_api::Plant::spec(&plant), data))
}
