//! `ebpilco repeat`: independent seeds of one or more configs, run in parallel as
//! child processes of this binary (`ebpilco run CONFIG --seed N --out DIR`, with the
//! repeat's `--plant` and `--set`), each into its own folder `OUT/<name>/seed<N>`
//! (`--name`, default the config's file stem), then aggregated.
//!
//! Child processes rather than threads: each run keeps its own rayon pool, its own
//! progress, log and exit status, and one crashing run cannot take the others down.
//! The folder on disk is the state: a seed whose folder holds every trial's
//! `state.json` is skipped, a partial one is continued with `--resume`, so a killed
//! `repeat` started again loses no finished trial.
//!
//! Each seed reads its config when it starts, so `repeat` keeps every config's
//! resolved document (after `extends`, `--plant` and `--set`) from its own start and
//! refuses to start a seed once it has changed, whichever file changed it (the config,
//! a base it extends, the `--plant` file): a config edited during a long repeat would
//! otherwise mix two methods under one name.

use std::collections::VecDeque;
use std::fs::OpenOptions;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex, mpsc};

use anyhow::{Context, Result, bail};

use crate::ExperimentConfig;
use crate::seeds::Shard;
use crate::stats::aggregate::{self, RunStats};
use crate::stats::discover;
use ebpilco_api::config::{Overrides, compose};

/// What `repeat` runs and where.
#[derive(Debug, Clone)]
pub struct RepeatOptions {
    /// Experiment configs, one method each.
    pub configs: Vec<PathBuf>,
    /// The method's folder name (default: each config's file stem).
    pub name: Option<String>,
    /// `--plant` and `--set`, for every config and seed.
    pub overrides: Overrides,
    /// Seeds of every config.
    pub seeds: Vec<u64>,
    /// Child processes at once.
    pub jobs: usize,
    /// rayon threads inside each child (`RAYON_NUM_THREADS`).
    pub threads_per_run: usize,
    /// Output folder.
    pub out: PathBuf,
    /// Only this shard of the seed list.
    pub shard: Option<Shard>,
    /// What each finished seed's folder keeps.
    pub keep: Keep,
    /// With [`Keep::Final`], the seeds whose final `model.json` is kept (`None`:
    /// every seed's).
    pub model_seeds: Option<Vec<u64>>,
    /// Each child's `--log-every` (`None`: the child logs only its trial table).
    pub log_every: Option<usize>,
}

/// What a finished seed's folder keeps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Keep {
    /// Everything, including each trial's resume state.
    #[default]
    All,
    /// The compact form (see [`crate::compact`]): what the results need, no resume
    /// state; applied to seeds finished by earlier repeats too.
    Final,
}

/// One seed of one config.
#[derive(Debug, Clone)]
struct Job {
    config: PathBuf,
    /// The config's resolved document when `repeat` started.
    resolved: Arc<String>,
    stem: String,
    seed: u64,
    dir: PathBuf,
}

/// How a job ended.
enum Outcome {
    /// Finished; a note for its line (what `--keep` compacted, or empty).
    Done(String),
    Failed(String),
}

/// How far the run in `dir` got: complete trials counted by their `state.json`
/// (the runner writes it last), up to `total`. A finished run whose folder was
/// compacted (each trial's resume state deleted, its `summary.json` kept) counts as
/// complete when its summary lists all `total` trials.
fn complete_trials(dir: &Path, total: usize) -> usize {
    let resumable = (0..total)
        .take_while(|t| dir.join(format!("trial_{t:03}/state.json")).is_file())
        .count();
    if resumable < total && summary_trials(dir) >= total {
        return total;
    }
    resumable
}

/// The number of trials the run's `summary.json` lists (0 if it has none).
fn summary_trials(dir: &Path) -> usize {
    discover::read_run(dir).map_or(0, |run| run.trials.len())
}

/// The resolved document of `config` under `overrides`, as TOML text.
fn resolved(config: &Path, overrides: &Overrides) -> Result<String> {
    Ok(compose(config, overrides)?.to_toml())
}

/// Fails if `config` under `overrides` no longer resolves to `text` (what it
/// resolved to when `repeat` started).
fn check_unchanged(config: &Path, overrides: &Overrides, text: &str) -> Result<()> {
    if resolved(config, overrides)? != text {
        bail!(
            "{} (with the files it extends and the --plant file) changed after this repeat \
             started; the seeds still to run would use another config than the finished ones. \
             Restore it, or run the new config with another --out (or --name)",
            config.display()
        );
    }
    Ok(())
}

/// The method's name: `name` when given (a plain folder name), else the file stem
/// of `config`.
pub fn method_name(config: &Path, name: Option<&str>) -> Result<String> {
    match name {
        Some(n) if n.is_empty() || n == "." || n == ".." || n.contains(['/', '\\']) => {
            bail!("--name {n:?}: must be a plain folder name")
        }
        Some(n) => Ok(n.to_string()),
        None => config_stem(config),
    }
}

/// The file stem of `config` (the method's name).
pub fn config_stem(config: &Path) -> Result<String> {
    config
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .filter(|s| !s.is_empty())
        .with_context(|| format!("{}: a config needs a file name", config.display()))
}

/// Runs every seed of every config (skipping finished ones), prints one line per
/// seed, aggregates everything under `opts.out`, and fails at the end if any seed
/// failed.
pub fn repeat(opts: &RepeatOptions) -> Result<()> {
    if opts.jobs == 0 || opts.threads_per_run == 0 {
        bail!("--jobs and --threads-per-run must be positive");
    }
    let seeds = match opts.shard {
        Some(shard) => shard.select(&opts.seeds),
        None => opts.seeds.clone(),
    };
    let mut jobs = Vec::new();
    let mut skipped = Vec::new();
    let mut stems: Vec<String> = Vec::new();
    for config in &opts.configs {
        // Every config is checked before any work starts.
        let cfg = ExperimentConfig::load_with(config, &opts.overrides)?;
        let resolved = Arc::new(resolved(config, &opts.overrides)?);
        let total: usize = cfg.stages.iter().map(|s| s.trials()).sum();
        let stem = method_name(config, opts.name.as_deref())?;
        if stems.contains(&stem) {
            bail!(
                "two runs are named {stem}: their seeds would share {}; give them different \
                 file names or run them separately with --name",
                opts.out.join(&stem).display()
            );
        }
        stems.push(stem.clone());
        for &seed in &seeds {
            let dir = opts.out.join(&stem).join(format!("seed{seed}"));
            let done = complete_trials(&dir, total);
            let job = Job {
                config: config.clone(),
                resolved: resolved.clone(),
                stem: stem.clone(),
                seed,
                dir,
            };
            if total > 0 && done == total {
                skipped.push(job);
            } else {
                jobs.push(job);
            }
        }
    }
    println!(
        "{} run(s) of {} config(s) into {}: {} to run, {} already complete; {} at once",
        jobs.len() + skipped.len(),
        opts.configs.len(),
        opts.out.display(),
        jobs.len(),
        skipped.len(),
        opts.jobs.min(jobs.len().max(1))
    );
    println!(
        "{:<24} {:>6} {:>12} {:>8} {:>14} {:>10}",
        "method", "seed", "final cost", "success", "first success", "seconds"
    );
    let mut failures = Vec::new();
    for job in &skipped {
        let note = match compact_if_asked(job, opts) {
            Ok(note) if note.is_empty() => "(already complete)".to_string(),
            Ok(note) => format!("(already complete; {note})"),
            Err(e) => {
                failures.push(format!("{} seed {}: {e:#}", job.stem, job.seed));
                format!("(already complete; not compacted: {e:#})")
            }
        };
        println!("{}", seed_line(job, &note));
    }
    failures.extend(run_all(jobs, opts)?);
    let failed = || format!("{} run(s) failed:\n  {}", failures.len(), failures.join("\n  "));
    let methods = match discover::find_runs(std::slice::from_ref(&opts.out)) {
        Ok(m) => m,
        Err(e) if !failures.is_empty() => bail!("{}\n(nothing to aggregate: {e:#})", failed()),
        Err(e) => return Err(e),
    };
    let md = aggregate::write(&aggregate::aggregate(&methods), &opts.out)?;
    println!();
    print!("{md}");
    println!(
        "\nsummary: {}, {}",
        opts.out.join("summary.json").display(),
        opts.out.join("summary.md").display()
    );
    if !failures.is_empty() {
        bail!("{}", failed());
    }
    Ok(())
}

/// Runs the jobs, `opts.jobs` at a time, printing a line as each ends; returns the
/// failures (seed and log).
fn run_all(jobs: Vec<Job>, opts: &RepeatOptions) -> Result<Vec<String>> {
    let exe = own_binary()?;
    let workers = opts.jobs.min(jobs.len());
    let queue = Mutex::new(VecDeque::from(jobs));
    let (tx, rx) = mpsc::channel::<(Job, Outcome)>();
    let mut failures = Vec::new();
    std::thread::scope(|scope| {
        for _ in 0..workers {
            let tx = tx.clone();
            let (queue, exe) = (&queue, &exe);
            scope.spawn(move || {
                while let Some(job) = next_job(queue) {
                    let outcome = run_child(exe, &job, opts);
                    if tx.send((job, outcome)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for (job, outcome) in rx {
            let outcome = match outcome {
                Outcome::Done(_) => match compact_if_asked(&job, opts) {
                    Ok(note) => Outcome::Done(note),
                    Err(e) => Outcome::Failed(format!("{e:#}")),
                },
                failed => failed,
            };
            match outcome {
                Outcome::Done(note) => println!("{}", seed_line(&job, &note)),
                Outcome::Failed(why) => {
                    let line = format!(
                        "{} seed {}: {why}; log: {}",
                        job.stem,
                        job.seed,
                        job.dir.join("log.txt").display()
                    );
                    println!(
                        "{:<24} {:>6} FAILED ({why}), log: {}",
                        job.stem,
                        job.seed,
                        job.dir.join("log.txt").display()
                    );
                    failures.push(line);
                }
            }
        }
    });
    Ok(failures)
}

/// The binary the seeds run. On Linux `/proc/self/exe`: the file this process was
/// started from even after `cargo build` has replaced the file at its path, so a
/// repeat that runs for hours keeps running every seed with one binary (the path
/// would hand later seeds the new build). Elsewhere the path.
fn own_binary() -> Result<PathBuf> {
    let proc_exe = Path::new("/proc/self/exe");
    if cfg!(target_os = "linux") && proc_exe.exists() {
        return Ok(proc_exe.to_path_buf());
    }
    std::env::current_exe().context("finding the ebpilco binary to run the seeds")
}

/// The next job; the queue's lock is released before the job runs.
fn next_job(queue: &Mutex<VecDeque<Job>>) -> Option<Job> {
    queue.lock().ok()?.pop_front()
}

/// Runs one seed as `ebpilco run`, its output appended to `log.txt` in its folder.
fn run_child(exe: &Path, job: &Job, opts: &RepeatOptions) -> Outcome {
    let threads = opts.threads_per_run;
    let attempt = || -> Result<Outcome> {
        check_unchanged(&job.config, &opts.overrides, &job.resolved)?;
        std::fs::create_dir_all(&job.dir).with_context(|| format!("creating {}", job.dir.display()))?;
        let log_path = job.dir.join("log.txt");
        let mut log = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .with_context(|| format!("opening {}", log_path.display()))?;
        let mut cmd = Command::new(exe);
        cmd.arg("run")
            .arg(&job.config)
            .arg("--seed")
            .arg(job.seed.to_string())
            .arg("--out")
            .arg(&job.dir);
        // Always --resume: the folder holds this seed's log.txt already, and a folder
        // without a complete trial (a seed killed in its first) starts fresh.
        cmd.arg("--resume");
        if let Some(every) = opts.log_every {
            cmd.arg("--log-every").arg(every.to_string());
        }
        if let Some(plant) = &opts.overrides.plant {
            cmd.arg("--plant").arg(plant);
        }
        for assignment in &opts.overrides.set {
            cmd.arg("--set").arg(assignment);
        }
        stop_with_parent(&mut cmd);
        // The version, not the executable's path: run folders are committed and must
        // not hold a machine's absolute paths.
        writeln!(
            log,
            "$ {cmd:?} (RAYON_NUM_THREADS={threads}; ebpilco {})",
            env!("CARGO_PKG_VERSION")
        )
        .with_context(|| format!("writing {}", log_path.display()))?;
        let status = cmd
            .env("RAYON_NUM_THREADS", threads.to_string())
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .status()
            .with_context(|| format!("starting {}", exe.display()))?;
        Ok(if status.success() {
            Outcome::Done(String::new())
        } else {
            Outcome::Failed(format!("exited with {status}"))
        })
    };
    attempt().unwrap_or_else(|e| Outcome::Failed(format!("{e:#}")))
}

/// Makes the child run stop (SIGTERM) when `repeat` dies, however it dies: killed by
/// hand or by `timeout`, a run left behind would keep writing into its seed folder
/// while a restarted `repeat` resumes the same seed there. Its finished trials are
/// on disk already; the trial in progress is lost either way.
#[cfg(target_os = "linux")]
fn stop_with_parent(cmd: &mut Command) {
    use std::os::unix::process::CommandExt as _;
    // SAFETY: only async-signal-safe calls (prctl, getppid) run between fork and exec.
    let parent = unsafe { libc::getpid() };
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // `repeat` may have died before the prctl took effect.
            if libc::getppid() != parent {
                return Err(std::io::Error::other("repeat exited"));
            }
            Ok(())
        });
    }
}

/// Elsewhere a child outlives a killed `repeat` (its finished trials are safe; stop
/// it by hand before restarting the seed).
#[cfg(not(target_os = "linux"))]
fn stop_with_parent(_cmd: &mut Command) {}

/// Compacts the finished seed's folder if `keep` asks for it; a note for its line
/// (empty when nothing was removed).
fn compact_if_asked(job: &Job, opts: &RepeatOptions) -> Result<String> {
    if opts.keep == Keep::All {
        return Ok(String::new());
    }
    let keep_model = opts
        .model_seeds
        .as_ref()
        .is_none_or(|seeds| seeds.contains(&job.seed));
    let done = crate::compact::compact(&job.dir, keep_model)?;
    Ok(if done.files == 0 {
        String::new()
    } else {
        format!(
            "compacted: {} files, {:.1} MB",
            done.files,
            done.bytes as f64 / 1e6
        )
    })
}

/// `method seed final-cost success first-success seconds` from the seed's summary.
fn seed_line(job: &Job, note: &str) -> String {
    match discover::read_run(&job.dir) {
        Ok(run) => {
            let s = RunStats::of(&run);
            format!(
                "{:<24} {:>6} {:>12.4} {:>8} {:>14} {:>10.1} {note}",
                job.stem,
                job.seed,
                s.final_cost,
                if s.final_success { "yes" } else { "no" },
                s.first_success.map_or("-".into(), |t| t.to_string()),
                s.seconds
            )
            .trim_end()
            .to_string()
        }
        Err(e) => format!("{:<24} {:>6} cannot read the run: {e:#}", job.stem, job.seed),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A config edited after `repeat` read it is named; the unchanged one passes.
    #[test]
    fn a_config_changed_during_a_repeat_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("method.toml");
        let none = Overrides::default();
        std::fs::write(&path, "seed = 1\n").unwrap();
        let text = resolved(&path, &none).unwrap();
        check_unchanged(&path, &none, &text).unwrap();
        // A comment does not change the document.
        std::fs::write(&path, "# the same\nseed = 1\n").unwrap();
        check_unchanged(&path, &none, &text).unwrap();
        std::fs::write(&path, "seed = 2\n").unwrap();
        let err = format!("{:#}", check_unchanged(&path, &none, &text).unwrap_err());
        assert!(
            err.contains("method.toml (with the files it extends and the --plant file) changed"),
            "{err}"
        );
        std::fs::remove_file(&path).unwrap();
        let err = format!("{:#}", check_unchanged(&path, &none, &text).unwrap_err());
        assert!(err.contains("method.toml: cannot read the config"), "{err}");
    }

    /// A base file or a --plant file that changes is noticed like the config itself.
    #[test]
    fn a_changed_base_or_plant_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("base.toml");
        let variant = dir.path().join("variant.toml");
        let plant = dir.path().join("plant.toml");
        std::fs::write(&base, "seed = 1\n").unwrap();
        std::fs::write(&variant, "extends = \"base.toml\"\n").unwrap();
        std::fs::write(&plant, "[plant]\ntype = \"CartPoleOde\"\n").unwrap();
        let overrides = Overrides {
            plant: Some(plant.clone()),
            set: vec!["rollout.horizon=2.0".into()],
        };
        let text = resolved(&variant, &overrides).unwrap();
        assert!(
            text.contains("seed = 1") && text.contains("horizon = 2.0"),
            "{text}"
        );
        check_unchanged(&variant, &overrides, &text).unwrap();
        std::fs::write(&base, "seed = 2\n").unwrap();
        assert!(check_unchanged(&variant, &overrides, &text).is_err());
        std::fs::write(&base, "seed = 1\n").unwrap();
        check_unchanged(&variant, &overrides, &text).unwrap();
        std::fs::write(&plant, "[plant]\ntype = \"CartPoleOde\"\npole_length = 0.6\n").unwrap();
        assert!(check_unchanged(&variant, &overrides, &text).is_err());
    }
}
