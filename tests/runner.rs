//! The experiment runner end to end: iLQR on the true model, GP-iLQR with kill and
//! resume, and configs rejected before any work starts.

mod common;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use common::{ebpilco, stdout as ok};

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn ilqr_on_the_true_model_swings_up() {
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.csv");
    let text = ok(&ebpilco(&[
        "plan",
        "models/cartpole/ilqr-true-model.toml",
        "--out",
        plan.to_str().unwrap(),
    ]));
    println!("{text}");
    assert!(text.contains("nominal trajectory meets [success]"), "{text}");
    let cost: f64 = text
        .lines()
        .last()
        .unwrap()
        .strip_prefix("cost: ")
        .unwrap()
        .parse()
        .unwrap();
    assert!(cost.is_finite() && cost < 10.0, "{cost}");
    let rows: Vec<String> = std::fs::read_to_string(&plan)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(rows[0], "t,p,p_dot,theta,theta_dot,u");
    assert_eq!(rows.len(), 1 + 61);
    assert!(
        rows[61].starts_with("3,") && rows[61].ends_with(','),
        "{}",
        rows[61]
    );
    let gains = std::fs::read_to_string(dir.path().join("plan-gains.csv")).unwrap();
    assert!(
        gains.starts_with("t,k_u,K_u_p,K_u_p_dot,K_u_theta,K_u_theta_dot\n"),
        "{gains}"
    );
    assert_eq!(gains.lines().count(), 1 + 60);
}

/// `ebpilco run` of the cart-pole GP-iLQR config, seed 3, into `out` (with `extra`).
fn gp_ilqr_seed3(out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "run",
        "models/cartpole/gp-ilqr.toml",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    ok(&ebpilco(&args))
}

/// Kills a GP-iLQR run once three trials are on disk, resumes it, and compares with
/// an uninterrupted run of the same seed: every later trial must be identical.
#[test]
fn a_killed_run_resumes_to_the_same_result() {
    let dir = tempfile::tempdir().unwrap();
    let (full, killed) = (dir.path().join("full"), dir.path().join("killed"));
    gp_ilqr_seed3(&full, &[]);

    let mut child = Command::new(env!("CARGO_BIN_EXE_ebpilco"))
        .args([
            "run",
            "models/cartpole/gp-ilqr.toml",
            "--seed",
            "3",
            "--out",
            killed.to_str().unwrap(),
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !killed.join("trial_002/state.json").exists() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the run never finished trial 3"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let done = (0..6)
        .filter(|t| killed.join(format!("trial_{t:03}/state.json")).exists())
        .count();
    assert!((3..6).contains(&done), "killed after {done} trials");

    let text = gp_ilqr_seed3(&killed, &["--resume"]);
    assert!(text.contains("6 trial(s)"), "{text}");
    let (a, b) = (summary(&full), summary(&killed));
    assert_eq!(a["seed"], 3);
    for t in 0..6 {
        for key in ["trial", "stage", "cost", "success"] {
            assert_eq!(a["trials"][t][key], b["trials"][t][key], "trial {t} {key}");
        }
        let name = format!("trial_{t:03}/rollout.json");
        assert_eq!(
            std::fs::read_to_string(full.join(&name)).unwrap(),
            std::fs::read_to_string(killed.join(&name)).unwrap(),
            "{name}"
        );
    }
    // Every trial's files are there, and the trajectory has one row per state.
    let csv = std::fs::read_to_string(full.join("trial_005/trajectory.csv")).unwrap();
    assert!(
        csv.starts_with("t,p,p_dot,theta,theta_dot,measured_p,"),
        "{}",
        &csv[..80]
    );
    assert_eq!(csv.lines().count(), 62);
    for f in ["metrics.json", "policy.json", "model.json", "state.json"] {
        assert!(full.join("trial_005").join(f).exists(), "{f}");
    }
    assert!(!full.join("trial_000/policy.json").exists());

    // A folder written before the stages kept their runtime state apart holds each
    // whole stage (settings and state) in state.json under `stages`: it resumes to the
    // same trials.
    let legacy = dir.path().join("legacy");
    std::fs::create_dir_all(&legacy).unwrap();
    std::fs::copy(full.join("config.toml"), legacy.join("config.toml")).unwrap();
    for t in 0..3 {
        let (from, to) = (
            full.join(format!("trial_{t:03}")),
            legacy.join(format!("trial_{t:03}")),
        );
        std::fs::create_dir_all(&to).unwrap();
        for f in std::fs::read_dir(&from).unwrap() {
            let f = f.unwrap().path();
            std::fs::copy(&f, to.join(f.file_name().unwrap())).unwrap();
        }
    }
    let state_file = legacy.join("trial_002/state.json");
    let mut state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&state_file).unwrap()).unwrap();
    let saved = state["stage_states"].as_array().unwrap().clone();
    let stages: Vec<serde_json::Value> = a["config"]["stages"]
        .as_array()
        .unwrap()
        .iter()
        .zip(&saved)
        .map(|(settings, saved)| {
            let mut whole = settings.clone();
            if let Some(fields) = saved.as_object() {
                for (k, v) in fields.iter().filter(|(_, v)| !v.is_null()) {
                    whole[k] = v.clone();
                }
            }
            whole
        })
        .collect();
    assert!(stages[1]["plans_made"] == 2, "{:?}", stages[1]);
    let object = state.as_object_mut().unwrap();
    object.remove("stage_states");
    object.insert("stages".into(), serde_json::Value::Array(stages));
    std::fs::write(&state_file, serde_json::to_string(&state).unwrap()).unwrap();
    gp_ilqr_seed3(&legacy, &["--resume"]);
    for t in 3..6 {
        let name = format!("trial_{t:03}/rollout.json");
        assert_eq!(
            std::fs::read_to_string(full.join(&name)).unwrap(),
            std::fs::read_to_string(legacy.join(&name)).unwrap(),
            "legacy resume: {name}"
        );
    }
}

#[test]
fn bad_experiment_configs_fail_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let base =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("models/cartpole/gp-ilqr.toml"))
            .unwrap();
    let cases = [
        (base.replace("type = \"RandomExploration\"", "type = \"RandomWalk\""), "unknown variant `RandomWalk`"),
        (
            base.replace("[model]\ntype = \"SpeedIntegrationGp\"", "[unused]\ntype = \"x\""),
            "unknown field `unused`",
        ),
        (
            base.replace("[model]\ntype = \"SpeedIntegrationGp\"   # one GP per velocity change, positions integrated\n", ""),
            "IlqrExploration: needs [model] in the config",
        ),
        (base.replace("horizon = 3.0", "horizon = 3.01"), "rollout.horizon: must be a positive multiple"),
        (base.replace("noise_std = 0.01", "noise_std = -0.01"), "rollout.noise_std: must be a non-negative"),
    ];
    for (i, (text, expected)) in cases.iter().enumerate() {
        assert_ne!(text, &base, "case {i} did not change the config");
        let cfg = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&cfg, text).unwrap();
        let out_dir = dir.path().join(format!("out{i}"));
        let out = ebpilco(&["run", cfg.to_str().unwrap(), "--out", out_dir.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(expected), "case {i}: {err}");
        assert!(!out_dir.exists(), "case {i}: work started");
    }
}

/// A short MC-PILCO run (few particles, basis functions and steps): it runs through
/// the runner, records its files, and the optimiser lowers the particle cost.
/// `models/cartpole/mc-pilco.toml` made quick: 30 basis functions, 40 particles,
/// `trials` MC-PILCO trials of which the first takes `first_steps` steps.
fn short_cartpole_mc_pilco(trials: usize, first_steps: usize) -> String {
    let base =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("models/cartpole/mc-pilco.toml"))
            .unwrap();
    let short = base
        .replace("basis = 200", "basis = 30")
        .replace(
            "type = \"McPilcoTrials\"\ntrials = 5",
            &format!("type = \"McPilcoTrials\"\ntrials = {trials}"),
        )
        .replace("particles = 400", "particles = 40")
        .replace("first_steps = 2000", &format!("first_steps = {first_steps}"));
    assert_ne!(short, base);
    short
}

#[test]
fn a_short_mc_pilco_run_improves_the_policy() {
    let dir = tempfile::tempdir().unwrap();
    let short = short_cartpole_mc_pilco(1, 60);
    let cfg = dir.path().join("short.toml");
    std::fs::write(&cfg, short).unwrap();
    let out = dir.path().join("run");
    let text = ok(&ebpilco(&[
        "run",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(text.contains("McPilcoTrials"), "{text}");
    assert!(
        !std::fs::read_to_string(out.join("config.toml"))
            .unwrap()
            .contains("particle_margin"),
        "a default margin leaves the resolved config as it was"
    );
    let s = summary(&out);
    let details: std::collections::HashMap<String, f64> = serde_json::from_value(serde_json::Value::Object(
        s["trials"][1]["details"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| (d[0].as_str().unwrap().to_string(), d[1].clone()))
            .collect(),
    ))
    .unwrap();
    assert_eq!(details["optimization_steps"], 60.0);
    assert!(
        details["final_particle_cost"] < details["initial_particle_cost"],
        "{details:?}"
    );
    assert!(!details.contains_key("particle_steps"), "{details:?}");

    // With a margin the particles run past the trial's 3 s: 0.5 s = 10 more steps,
    // and the particle cost sums over them too.
    let margin = dir.path().join("margin");
    ok(&ebpilco(&[
        "run",
        cfg.to_str().unwrap(),
        "--out",
        margin.to_str().unwrap(),
        "--set",
        "stages.2.particle_margin=0.5",
        "--max-trials",
        "2",
    ]));
    let m = summary(&margin);
    let detail = |name: &str| -> f64 {
        m["trials"][1]["details"]
            .as_array()
            .unwrap()
            .iter()
            .find(|d| d[0] == name)
            .unwrap_or_else(|| panic!("no {name}: {m}"))[1]
            .as_f64()
            .unwrap()
    };
    assert_eq!(detail("particle_steps"), 70.0);
    assert!(
        detail("initial_particle_cost") > details["initial_particle_cost"],
        "the same policy pays for 10 more steps: {} vs {}",
        detail("initial_particle_cost"),
        details["initial_particle_cost"]
    );
    assert_eq!(
        m["trials"][0]["cost"], s["trials"][0]["cost"],
        "the random trial is the same"
    );
    let policy = std::fs::read_to_string(out.join("trial_001/policy.json")).unwrap();
    assert!(
        policy.contains("\"type\":\"RbfPolicy\"") && policy.contains("\"weights\""),
        "{}",
        &policy[..200]
    );
}

/// A short EB-MC-PILCO run (one iLQR trial, pretraining, one short MC-PILCO trial):
/// the pretraining is booked on the MC-PILCO trial, and a run stopped right before
/// that trial and resumed repeats the pretraining to the same result.
#[test]
fn a_short_eb_mc_pilco_run_pretrains_and_resumes_before_the_pretraining() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("models/cartpole/eb-mc-pilco.toml"),
    )
    .unwrap();
    let short = base
        .replace("basis = 200", "basis = 30")
        .replace("trials = 3            #", "trials = 1            #")
        .replace(
            "type = \"McPilcoTrials\"\ntrials = 2",
            "type = \"McPilcoTrials\"\ntrials = 1",
        )
        .replace("trajectories = 10", "trajectories = 4")
        .replace("particles = 400", "particles = 40")
        .replace("first_steps = 2000", "first_steps = 30");
    let cfg = dir.path().join("short.toml");
    std::fs::write(&cfg, &short).unwrap();
    let (full, stopped) = (dir.path().join("full"), dir.path().join("stopped"));
    let run = |out: &Path, extra: &[&str]| {
        let mut args = vec!["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        ok(&ebpilco(&args))
    };
    run(&full, &[]);
    run(&stopped, &["--max-trials", "2"]);
    assert!(!stopped.join("trial_002").exists());
    run(&stopped, &["--resume"]);
    let (a, b) = (summary(&full), summary(&stopped));
    let trial = &a["trials"][2];
    assert_eq!(trial["stage"], "McPilcoTrials");
    let details: std::collections::HashMap<String, f64> = trial["details"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| (d[0].as_str().unwrap().to_string(), d[1].as_f64().unwrap()))
        .collect();
    assert_eq!(details["pretrain_points"], 4.0 * 60.0, "{details:?}");
    assert!(details["pretrain_input_rmse"] < 1.0, "{details:?}");
    // The config replans on the refitted model before pretraining.
    assert!(
        details["replan_cost"].is_finite() && details["replan_iterations"] >= 1.0,
        "{details:?}"
    );
    assert!(trial["optimize_seconds"].as_f64().unwrap() >= details["pretrain_seconds"]);
    for name in ["trial_002/rollout.json", "trial_002/policy.json"] {
        assert_eq!(
            std::fs::read_to_string(full.join(name)).unwrap(),
            std::fs::read_to_string(stopped.join(name)).unwrap(),
            "{name}"
        );
    }
    assert_eq!(a["trials"][2]["cost"], b["trials"][2]["cost"]);
    // The statistics count the trials a preparation stage (which has none) adds.
    let agg = dir.path().join("agg");
    let text = ok(&ebpilco(&[
        "aggregate",
        full.to_str().unwrap(),
        "--out",
        agg.to_str().unwrap(),
    ]));
    assert!(
        text.contains("1 complete run(s) of 3 trial(s)") && text.contains("McPilcoTrials"),
        "{text}"
    );
}

/// `--resume` on a folder without a complete trial (a run killed in its first trial,
/// or a new folder) starts the run as new: config.toml written, policy initialised,
/// the same trials as a fresh run.
#[test]
fn resume_without_a_complete_trial_starts_fresh() {
    let dir = tempfile::tempdir().unwrap();
    let (fresh, resumed) = (dir.path().join("fresh"), dir.path().join("resumed"));
    std::fs::create_dir_all(&resumed).unwrap();
    for (out, extra) in [(&fresh, None), (&resumed, Some("--resume"))] {
        let mut args = vec![
            "run",
            "models/cartpole/gp-ilqr.toml",
            "--out",
            out.to_str().unwrap(),
            "--max-trials",
            "2",
        ];
        args.extend(extra);
        ok(&ebpilco(&args));
    }
    for name in ["config.toml", "trial_001/rollout.json"] {
        assert_eq!(
            std::fs::read_to_string(fresh.join(name)).unwrap(),
            std::fs::read_to_string(resumed.join(name)).unwrap(),
            "{name}"
        );
    }
}

/// `until_success` ends GP-iLQR exploration at its first trial that meets `[success]`
/// and hands its unused trials to MC-PILCO (the run keeps its total); a run stopped
/// right after the handover resumes to the same schedule and results; and the key
/// on the last stage with trials is refused, since no stage could take the trials.
#[test]
fn an_exploration_stage_ending_on_success_hands_its_trials_on() {
    let dir = tempfile::tempdir().unwrap();
    let short = [
        "stages.2.trials=5",
        "stages.2.until_success=true",
        "stages.4.trials=1",
        "policy.basis=30",
        "stages.3.trajectories=4",
        "stages.4.optimizer.particles=40",
        "stages.4.optimizer.first_steps=30",
        "stages.4.optimizer.steps=30",
    ];
    let run = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "run",
            "models/cartpole/eb-mc-pilco.toml",
            "--out",
            out.to_str().unwrap(),
        ];
        for s in short {
            args.extend(["--set", s]);
        }
        args.extend_from_slice(extra);
        let out = ebpilco(&args);
        let log = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(out.status.success(), "{log}");
        log
    };
    let (full, stopped) = (dir.path().join("full"), dir.path().join("stopped"));
    let text = run(&full, &["--log-every", "1000"]);
    let a = summary(&full);
    let trials = a["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 1 + 5 + 1, "the total is the stages' trials");
    let first = trials
        .iter()
        .position(|t| t["success"] == true)
        .expect("an iLQR trial of seed 1 succeeds");
    assert!((1..5).contains(&first), "first success at trial {first}");
    for (t, trial) in trials.iter().enumerate() {
        let stage = match t {
            0 => "RandomExploration",
            t if t <= first => "IlqrExploration",
            _ => "McPilcoTrials",
        };
        assert_eq!(trial["stage"], stage, "trial {t}");
    }
    let handed = 5 - first;
    assert!(
        text.contains(&format!(
            "trial {} met [success]: IlqrExploration hands its {handed} unused trial(s)",
            first + 1
        )),
        "{text}"
    );

    let stop_at = (first + 1).to_string();
    run(&stopped, &["--max-trials", &stop_at]);
    assert!(!stopped.join(format!("trial_{:03}", first + 1)).exists());
    let text = run(&stopped, &["--resume", "--log-every", "1000"]);
    assert!(
        !text.contains("hands its"),
        "a resume does not announce the handover again: {text}"
    );
    let b = summary(&stopped);
    for t in 0..trials.len() {
        for key in ["stage", "cost", "success"] {
            assert_eq!(a["trials"][t][key], b["trials"][t][key], "trial {t} {key}");
        }
    }

    let out = ebpilco(&[
        "check",
        "models/cartpole/gp-ilqr.toml",
        "--set",
        "stages.2.until_success=true",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains("[[stages]] #2: IlqrExploration ends at its first successful trial")
            && err.contains("no stage with trials follows"),
        "{err}"
    );
}

/// With a `[hand_over]` table, a stage that ends early ends at its first trial that
/// meets that criterion instead of `[success]` (here one every trial meets: the first
/// iLQR trial hands over), each trial records whether it met it, a resume replays
/// the schedule from the record, and a `[hand_over]` no stage uses is refused, as is
/// a broken condition of it, by its own table's name.
#[test]
fn a_hand_over_criterion_ends_the_exploration_stage() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("models/cartpole/eb-mc-pilco.toml"),
    )
    .unwrap();
    let hand_over = "\n[hand_over]\nwindow = 0.1\n[[hand_over.conditions]]\nstate = \"p\"\ntarget = 0.0\ntolerance = 1e9\n";
    let cfg = dir.path().join("hand_over.toml");
    std::fs::write(&cfg, base.clone() + hand_over).unwrap();
    let short = [
        "stages.2.trials=3",
        "stages.2.until_success=true",
        "stages.4.trials=1",
        "policy.basis=30",
        "stages.3.trajectories=4",
        "stages.4.optimizer.particles=40",
        "stages.4.optimizer.first_steps=20",
        "stages.4.optimizer.steps=20",
    ];
    let run = |config: &Path, out: &Path, extra: &[&str]| {
        let mut args = vec!["run", config.to_str().unwrap(), "--out", out.to_str().unwrap()];
        for s in short {
            args.extend(["--set", s]);
        }
        args.extend_from_slice(extra);
        ebpilco(&args)
    };
    let (full, stopped) = (dir.path().join("full"), dir.path().join("stopped"));
    let out = run(&cfg, &full, &["--log-every", "1000"]);
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("trial 2 met [hand_over]: IlqrExploration hands its 2 unused trial(s)"),
        "{text}"
    );
    let a = summary(&full);
    let stages: Vec<&str> = a["trials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["stage"].as_str().unwrap())
        .collect();
    assert_eq!(
        stages,
        [
            "RandomExploration",
            "IlqrExploration",
            "McPilcoTrials",
            "McPilcoTrials",
            "McPilcoTrials"
        ]
    );
    for t in a["trials"].as_array().unwrap() {
        assert_eq!(t["hand_over"], true, "{t}");
    }
    assert_eq!(
        a["trials"][1]["success"], false,
        "[success] alone would not end the stage"
    );

    let out = run(&cfg, &stopped, &["--max-trials", "2"]);
    assert!(out.status.success());
    // A trial recorded without the criterion is judged on its rollout on resume.
    let metrics = stopped.join("trial_001/metrics.json");
    let text = std::fs::read_to_string(&metrics).unwrap();
    let without = text.replace("\"hand_over\": true,", "");
    assert_ne!(text, without);
    std::fs::write(&metrics, without).unwrap();
    let out = run(&cfg, &stopped, &["--resume"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let b = summary(&stopped);
    for t in 0..stages.len() {
        for key in ["stage", "cost", "success", "hand_over"] {
            assert_eq!(a["trials"][t][key], b["trials"][t][key], "trial {t} {key}");
        }
    }

    let unused = dir.path().join("unused.toml");
    std::fs::write(&unused, base.clone() + hand_over).unwrap();
    let out = ebpilco(&["check", unused.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("[hand_over]: has no effect"),
        "{err}"
    );
    let broken = dir.path().join("broken.toml");
    std::fs::write(
        &broken,
        base + &hand_over.replace("state = \"p\"", "state = \"q\""),
    )
    .unwrap();
    let out = ebpilco(&[
        "check",
        broken.to_str().unwrap(),
        "--set",
        "stages.2.until_success=true",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains("[[hand_over.conditions]] #1 `state`: no state is called \"q\""),
        "{err}"
    );
}

/// `McPilcoTrials` with a model of its own (`[stages.model]`, here the experiment's GP
/// with a stricter subset of data and warm-started fits): its trials optimise on and
/// save that model, the experiment's `[model]` is left alone, and a run stopped after
/// the first MC-PILCO trial resumes with the stage's fitted model to the same result.
#[test]
fn a_stage_model_is_used_saved_and_resumed() {
    let dir = tempfile::tempdir().unwrap();
    let short = short_cartpole_mc_pilco(2, 30).replace("steps = 4000", "steps = 30")
        + "\n[stages.model]\ntype = \"SpeedIntegrationGp\"\nwarm_start = true\n[stages.model.sod]\nthreshold = 0.05\nmode = \"absolute\"\n";
    let cfg = dir.path().join("short.toml");
    std::fs::write(&cfg, &short).unwrap();
    let (full, stopped) = (dir.path().join("full"), dir.path().join("stopped"));
    let run = |out: &Path, extra: &[&str]| {
        let mut args = vec!["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        ok(&ebpilco(&args))
    };
    run(&full, &[]);
    run(&stopped, &["--max-trials", "2"]);
    run(&stopped, &["--resume"]);
    let s = summary(&full);
    assert!(s["trials"][0].get("stage_model").is_none(), "{}", s["trials"][0]);
    for t in [1, 2] {
        assert_eq!(s["trials"][t]["stage_model"], true, "{}", s["trials"][t]);
        let model = std::fs::read_to_string(full.join(format!("trial_00{t}/model.json"))).unwrap();
        assert!(
            model.contains("\"warm_start\":true") && model.contains("\"absolute\""),
            "trial {t}'s model.json is the stage's model"
        );
    }
    // The stage's model (what the first MC-PILCO trial fitted) is in the resume state.
    let state = std::fs::read_to_string(stopped.join("trial_001/state.json")).unwrap();
    assert!(
        state.contains("\"warm_start\":true"),
        "{}",
        &state[..300.min(state.len())]
    );
    for name in [
        "trial_002/rollout.json",
        "trial_002/policy.json",
        "trial_002/model.json",
    ] {
        assert_eq!(
            std::fs::read_to_string(full.join(name)).unwrap(),
            std::fs::read_to_string(stopped.join(name)).unwrap(),
            "{name}"
        );
    }
    assert_eq!(s["trials"][2]["cost"], summary(&stopped)["trials"][2]["cost"]);

    // Without `[model]` the stage's own is enough; without either the config is refused.
    let no_model = short.replace(
        "[model]\ntype = \"SpeedIntegrationGp\"\n[model.sod]                 # the reference's subset of data\nthreshold = 0.5             # × each GP's trained noise std\nmode = \"relative\"\n",
        "",
    );
    assert_ne!(no_model, short);
    let cfg2 = dir.path().join("no-model.toml");
    std::fs::write(&cfg2, &no_model).unwrap();
    ok(&ebpilco(&["check", cfg2.to_str().unwrap()]));
    let neither = no_model.split("\n[stages.model]").next().unwrap().to_string();
    std::fs::write(&cfg2, &neither).unwrap();
    let out = ebpilco(&["check", cfg2.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("McPilcoTrials") && err.contains("[model]"),
        "{err}"
    );
}
