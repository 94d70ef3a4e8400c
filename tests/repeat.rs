//! Experiment statistics end to end: `repeat` (sharded, resumed and skipped),
//! `aggregate`, `compare` and `apply`, and their argument errors.

mod common;

use std::path::{Path, PathBuf};

use common::{ebpilco, stderr, stdout as ok};
use ebpilco::stats::percentile;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// GP-iLQR shortened to three trials of 1.5 s, written into `dir` as `short.toml`.
fn short_gp_ilqr(dir: &Path) -> PathBuf {
    let base = std::fs::read_to_string(Path::new(ROOT).join("models/cartpole/gp-ilqr.toml")).unwrap();
    let short = base.replace("horizon = 3.0", "horizon = 1.5").replace(
        "type = \"IlqrExploration\"\ntrials = 5",
        "type = \"IlqrExploration\"\ntrials = 2",
    );
    assert!(short.contains("horizon = 1.5") && short.contains("trials = 2"));
    let path = dir.join("short.toml");
    std::fs::write(&path, short).unwrap();
    path
}

/// The summary without wall-clock numbers (two separate runs of a seed take
/// different times, everything else is deterministic) and without folder paths.
fn without_seconds(v: &serde_json::Value) -> serde_json::Value {
    match v {
        serde_json::Value::Object(map) => serde_json::Value::Object(
            map.iter()
                .filter(|(k, _)| !k.contains("seconds") && *k != "dir")
                .map(|(k, v)| (k.clone(), without_seconds(v)))
                .collect(),
        ),
        serde_json::Value::Array(items) => {
            serde_json::Value::Array(items.iter().map(without_seconds).collect())
        }
        other => other.clone(),
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Two shards into one folder (one seed already begun by an interrupted run) plus
/// `aggregate` give the summary of one `repeat`; a second `repeat` skips every
/// seed; `compare` draws its PNGs.
#[test]
fn shards_and_aggregate_give_the_summary_of_one_repeat() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = short_gp_ilqr(tmp.path());
    let (one, sharded) = (tmp.path().join("one"), tmp.path().join("sharded"));
    let text = ok(&ebpilco(&[
        "repeat",
        s(&cfg),
        "--seeds",
        "1..=3",
        "--jobs",
        "2",
        "--out",
        s(&one),
    ]));
    println!("{text}");
    assert!(text.contains("| short | 3 |"), "{text}");
    for seed in 1..=3 {
        assert!(
            one.join(format!("short/seed{seed}/trial_002/state.json"))
                .is_file()
        );
        assert!(one.join(format!("short/seed{seed}/log.txt")).is_file());
    }
    // By default each seed's log shows its trials' phases and its solvers' progress
    // (`run --log-every 100`), so a long trial can be told from a hung one.
    let log1 = std::fs::read_to_string(one.join("short/seed1/log.txt")).unwrap();
    assert!(log1.contains("--log-every\" \"100"), "{log1}");
    assert!(log1.contains("trial 3 of 3: IlqrExploration"), "{log1}");
    assert!(
        log1.contains("lbfgs GP") && log1.contains("iteration 0 "),
        "{log1}"
    );

    // Seed 3 (shard 1) was interrupted after one trial: the shard continues it.
    let partial = sharded.join("short/seed3");
    ok(&ebpilco(&[
        "run",
        s(&cfg),
        "--seed",
        "3",
        "--out",
        s(&partial),
        "--max-trials",
        "1",
    ]));
    let a = ok(&ebpilco(&[
        "repeat",
        s(&cfg),
        "--seeds",
        "1..4",
        "--shard",
        "1/2",
        "--out",
        s(&sharded),
    ]));
    assert!(a.contains("2 to run") && !a.contains("short/seed2"), "{a}");
    ok(&ebpilco(&[
        "repeat",
        s(&cfg),
        "--seeds",
        "1,2,3",
        "--shard",
        "2/2",
        "--out",
        s(&sharded),
        "--log-every",
        "0",
    ]));
    let log = std::fs::read_to_string(partial.join("log.txt")).unwrap();
    assert!(log.contains("--resume"), "{log}");
    // `--log-every 0`: the seed's log holds only the command and the trial table.
    let log2 = std::fs::read_to_string(sharded.join("short/seed2/log.txt")).unwrap();
    assert!(
        !log2.contains("--log-every") && !log2.contains("iteration"),
        "{log2}"
    );
    let md = ok(&ebpilco(&["aggregate", s(&sharded)]));
    assert!(md.contains("seeds 1, 2, 3."), "{md}");
    let (x, y) = (
        json(&one.join("summary.json")),
        json(&sharded.join("summary.json")),
    );
    assert_eq!(without_seconds(&x), without_seconds(&y));
    assert_eq!(x["methods"][0]["seeds"], serde_json::json!([1, 2, 3]));
    assert_eq!(x["methods"][0]["per_trial"].as_array().unwrap().len(), 3);
    // Per-seed costs are the runs' own.
    let run1 = json(&one.join("short/seed1/summary.json"));
    assert_eq!(
        x["methods"][0]["runs"][0]["final_cost"],
        run1["trials"][2]["cost"]
    );
    assert!(
        std::fs::read_to_string(one.join("summary.md"))
            .unwrap()
            .contains("| trial | stage |")
    );

    let repeat_again = |extra: &[&str]| {
        let mut args = vec!["repeat", s(&cfg), "--seeds", "1..=3", "--out", s(&one)];
        args.extend(extra);
        ok(&ebpilco(&args))
    };
    let again = repeat_again(&[]);
    assert!(again.contains("0 to run, 3 already complete"), "{again}");

    // `--keep final` compacts the finished seeds: no resume state, of the trials only
    // the final one's trajectory, policy and model.
    let before = json(&one.join("summary.json"));
    let text = repeat_again(&["--keep", "final"]);
    assert!(
        text.contains("0 to run, 3 already complete") && text.contains("compacted: "),
        "{text}"
    );
    for seed in 1..=3 {
        let run = one.join(format!("short/seed{seed}"));
        for f in ["config.toml", "summary.json", "log.txt"] {
            assert!(run.join(f).is_file(), "seed {seed} {f}");
        }
        for t in 0..3 {
            let trial = run.join(format!("trial_{t:03}"));
            let last = t == 2;
            for (f, kept) in [
                ("metrics.json", false),
                ("trajectory.csv", last),
                ("state.json", false),
                ("rollout.json", false),
                ("model.json", last),
                ("policy.json", last),
            ] {
                assert_eq!(trial.join(f).is_file(), kept, "seed {seed} trial {t} {f}");
            }
        }
    }
    assert_eq!(
        without_seconds(&before),
        without_seconds(&json(&one.join("summary.json")))
    );
    // A second compaction removes nothing; the seeds stay finished.
    let again = repeat_again(&["--keep", "final"]);
    assert!(
        again.contains("0 to run, 3 already complete") && !again.contains("compacted: "),
        "{again}"
    );
    // As a clone has it (no empty trial folders), the folder compacts again.
    std::fs::remove_dir(one.join("short/seed3/trial_000")).unwrap();
    let again = repeat_again(&["--keep", "final"]);
    assert!(!again.contains("not compacted"), "{again}");
    // `run --resume` honours the completion marker: nothing is run or rewritten.
    let seed2 = one.join("short/seed2");
    let trajectory = std::fs::read(seed2.join("trial_002/trajectory.csv")).unwrap();
    let resumed = ebpilco(&["run", s(&cfg), "--seed", "2", "--out", s(&seed2), "--resume"]);
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&resumed.stdout),
        String::from_utf8_lossy(&resumed.stderr)
    );
    assert!(resumed.status.success(), "{said}");
    assert!(said.contains("3 trial(s) in"), "{said}");
    assert_eq!(
        std::fs::read(seed2.join("trial_002/trajectory.csv")).unwrap(),
        trajectory
    );
    assert!(!seed2.join("trial_002/state.json").exists());
    // The final policy still replays; an earlier one is named as compacted away.
    ok(&ebpilco(&["apply", s(&seed2), "--episodes", "1"]));
    let err = stderr(&ebpilco(&["apply", s(&seed2), "--trial", "1"]));
    assert!(err.contains("the folder is compacted"), "{err}");
    // An unfinished run is not compacted.
    let unfinished = tmp.path().join("unfinished");
    ok(&ebpilco(&[
        "run",
        s(&cfg),
        "--seed",
        "9",
        "--out",
        s(&unfinished),
        "--max-trials",
        "1",
    ]));
    let err = format!("{:#}", ebpilco::compact::compact(&unfinished, true).unwrap_err());
    assert!(err.contains("the run has finished 1 of 3 trials"), "{err}");
    assert!(unfinished.join("trial_000/state.json").is_file());

    // The figures regenerate from the compact form.
    let plots = tmp.path().join("plots");
    let text = ok(&ebpilco(&[
        "compare",
        s(&one),
        "--out",
        s(&plots),
        "--particles",
        "100",
    ]));
    for name in [
        "cost_per_trial.png",
        "time_to_solve.png",
        "trajectory_short_seed1.png",
        "trajectory_short_seed3.png",
    ] {
        let bytes = std::fs::read(plots.join(name)).unwrap_or_else(|_| panic!("{name}: {text}"));
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{name}");
        assert!(bytes.len() > 10_000, "{name}: {} bytes", bytes.len());
    }

    // `--models 1` drops the other seeds' final models; they still replay and
    // aggregate, and `compare` names their trajectory figures as skipped.
    let err = stderr(&ebpilco(&[
        "repeat",
        s(&cfg),
        "--seeds",
        "1..=3",
        "--out",
        s(&one),
        "--models",
        "1",
    ]));
    assert!(err.contains("--models applies to --keep final"), "{err}");
    let text = repeat_again(&["--keep", "final", "--models", "1"]);
    assert!(text.contains("compacted: 1 files"), "{text}");
    for (seed, kept) in [(1, true), (2, false), (3, false)] {
        let model = one.join(format!("short/seed{seed}/trial_002/model.json"));
        assert_eq!(model.is_file(), kept, "seed {seed}");
    }
    assert_eq!(
        without_seconds(&before),
        without_seconds(&json(&one.join("summary.json")))
    );
    ok(&ebpilco(&["apply", s(&seed2), "--episodes", "1"]));
    let plots = tmp.path().join("plots-models");
    let text = ok(&ebpilco(&[
        "compare",
        s(&one),
        "--out",
        s(&plots),
        "--particles",
        "100",
    ]));
    assert!(plots.join("trajectory_short_seed1.png").is_file(), "{text}");
    assert!(!plots.join("trajectory_short_seed2.png").exists(), "{text}");
    assert!(
        text.contains("seed 2: skipped") && text.contains("model.json"),
        "{text}"
    );
}

#[test]
fn percentiles_interpolate_linearly_like_numpy() {
    // numpy.percentile's default ("linear"): rank q/100·(n−1), computed by hand.
    let close = |a: Option<f64>, b: f64| assert!((a.unwrap() - b).abs() < 1e-12, "{a:?} vs {b}");
    close(percentile(&[1.0, 2.0, 3.0, 4.0], 5.0), 1.15);
    close(percentile(&[1.0, 2.0, 3.0, 4.0], 50.0), 2.5);
    close(percentile(&[1.0, 2.0, 3.0, 4.0], 95.0), 3.85);
    close(percentile(&[3.0, 1.0, 2.0], 5.0), 1.1);
    close(percentile(&[3.0, 1.0, 2.0], 95.0), 2.9);
    close(percentile(&[160.0, 10.0, 40.0, 20.0, 80.0], 5.0), 12.0);
    close(percentile(&[160.0, 10.0, 40.0, 20.0, 80.0], 95.0), 144.0);
    close(percentile(&[7.0], 95.0), 7.0);
    assert_eq!(percentile(&[], 50.0), None);
    assert_eq!(percentile(&[1.0], 101.0), None);
}

#[test]
fn bad_seeds_and_shards_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let cases = [
        (
            vec!["--seeds", "1..x"],
            "--seeds: \"x\" is not a seed; expected seeds like `1..=20`",
        ),
        (vec!["--seeds", "5..=2"], "--seeds: the range \"5..=2\" is empty"),
        (vec!["--seeds", "1,1"], "--seeds: seed 1 appears twice"),
        (
            vec!["--seeds", "1..=3", "--shard", "3/2"],
            "--shard: \"3/2\" is out of range; expected `i/n`",
        ),
        (
            vec!["--seeds", "1..=3", "--shard", "two"],
            "--shard: \"two\" is not of the form i/n",
        ),
    ];
    for (args, expected) in cases {
        let mut all = vec!["repeat", "models/cartpole/gp-ilqr.toml", "--out", s(&out)];
        all.extend(&args);
        let err = stderr(&ebpilco(&all));
        assert!(
            err.contains(expected) && !err.contains("panicked"),
            "{args:?}: {err}"
        );
        assert!(!out.exists(), "{args:?}: work started");
    }
    let err = stderr(&ebpilco(&["aggregate", s(tmp.path())]));
    assert!(err.contains("no run folders"), "{err}");
}

/// A seed whose folder holds another seed's run fails (its resume is refused); it is
/// reported with its log, the other seed still runs, and repeat exits non-zero.
#[test]
fn a_failing_seed_is_reported_and_the_others_finish() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = short_gp_ilqr(tmp.path());
    let out = tmp.path().join("out");
    let seed1 = out.join("short/seed1");
    ok(&ebpilco(&[
        "run",
        s(&cfg),
        "--seed",
        "2",
        "--out",
        s(&seed1),
        "--max-trials",
        "1",
    ]));
    let res = ebpilco(&[
        "repeat",
        s(&cfg),
        "--seeds",
        "1,3",
        "--jobs",
        "2",
        "--out",
        s(&out),
    ]);
    let (text, err) = (String::from_utf8_lossy(&res.stdout), stderr(&res));
    let log = seed1.join("log.txt");
    assert!(
        err.contains(&format!(
            "1 run(s) failed:\n  short seed 1: exited with exit status: 1; log: {}",
            log.display()
        )),
        "{err}"
    );
    assert!(text.contains("FAILED"), "{text}");
    let log = std::fs::read_to_string(&log).unwrap();
    assert!(log.contains("holds a run of another config or seed"), "{log}");
    assert!(out.join("short/seed3/trial_002/state.json").is_file());
    // The finished seed is aggregated; the broken one is listed as incomplete.
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.contains("seeds 3.") && md.contains("Incomplete, left out: seed 2"),
        "{md}"
    );
}

/// The known-model iLQR swing-up as a one-trial run (no exploration noise).
fn true_model_run_config(plant: &str) -> String {
    let base = std::fs::read_to_string(Path::new(ROOT).join("models/cartpole/ilqr-true-model.toml")).unwrap();
    let base = base.replace("[plant]\ntype = \"CartPoleOde\"\n", plant);
    format!(
        "{base}\n[[stages]]\ntype = \"IlqrExploration\"\ntrials = 1\nnoise = false\nrandom_first = false\n"
    )
}

/// A policy learned on the ODE replays on the ODE (cost close to the run's) and on
/// the rapier cart-pole; a run made with a rapier config (URDF path relative to
/// it) replays from the repository root; bad run folders are named.
#[test]
fn apply_replays_a_learned_policy_on_its_own_and_the_rapier_plant() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("true.toml");
    std::fs::write(&cfg, true_model_run_config("[plant]\ntype = \"CartPoleOde\"\n")).unwrap();
    let run = tmp.path().join("runs/true-seed1");
    ok(&ebpilco(&["run", s(&cfg), "--out", s(&run)]));
    let recorded = json(&run.join("summary.json"))["trials"][0]["cost"]
        .as_f64()
        .unwrap();
    let report =
        |text: &str| -> serde_json::Value { serde_json::from_str(text.lines().last().unwrap()).unwrap() };

    let own = ok(&ebpilco(&["apply", s(&run), "--episodes", "5"]));
    println!("{own}");
    let r = report(&own);
    assert_eq!((r["seed"].as_u64(), r["trial"].as_u64()), (Some(1), Some(0)));
    assert_eq!(r["success_rate"], 1.0, "{own}");
    let median = r["median_cost"].as_f64().unwrap();
    // Same plant, only the initial state and the measurement noise drawn anew.
    assert!(
        (median - recorded).abs() < 0.05 * recorded,
        "{median} vs {recorded}"
    );

    // --set changes the episodes' settings: without measurement noise and initial
    // spread every episode is the same (and differs from the noisy ones); a wrong key
    // is named.
    let exact = ok(&ebpilco(&[
        "apply",
        s(&run),
        "--episodes",
        "3",
        "--set",
        "rollout.noise_std=0",
        "--set",
        "rollout.x0_var=0",
    ]));
    let r_exact = report(&exact);
    assert_eq!(r_exact["set"][0], "rollout.noise_std=0", "{exact}");
    let costs: Vec<f64> = r_exact["costs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_f64().unwrap())
        .collect();
    assert!(costs.iter().all(|c| c == &costs[0]), "{exact}");
    assert!(
        r["costs"]
            .as_array()
            .unwrap()
            .iter()
            .all(|c| c.as_f64() != Some(costs[0])),
        "{own}"
    );
    // --x0-std: the config's own spread given per state draws the same episodes;
    // one value widens the positions and angles only.
    let per_state = report(&ok(&ebpilco(&[
        "apply",
        s(&run),
        "--episodes",
        "5",
        "--x0-std",
        "0.01,0.01,0.01,0.01",
    ])));
    assert_eq!(per_state["costs"], r["costs"]);
    let wide = report(&ok(&ebpilco(&[
        "apply",
        s(&run),
        "--episodes",
        "5",
        "--x0-std",
        "0.1",
    ])));
    assert_eq!(wide["x0_std"], serde_json::json!([0.1, 0.01, 0.1, 0.01]));
    assert_ne!(wide["costs"], r["costs"], "{wide}");
    for (arg, said) in [
        ("0.1,0.2", "--x0-std: 2 values for the 4 states"),
        ("-0.1", "-0.1 is not a finite std"),
    ] {
        let err = stderr(&ebpilco(&["apply", s(&run), &format!("--x0-std={arg}")]));
        assert!(err.contains(said), "{arg}: {err}");
    }
    let bad = ebpilco(&["apply", s(&run), "--set", "rollout.nosie_std=0"]);
    assert!(!bad.status.success());
    assert!(stderr(&bad).contains("nosie_std"), "{}", stderr(&bad));

    let rapier = ok(&ebpilco(&[
        "apply",
        s(&run),
        "--plant",
        "models/cartpole/simulate-rapier.toml",
        "--episodes",
        "3",
        "--seed",
        "7",
    ]));
    println!("{rapier}");
    let r = report(&rapier);
    assert_eq!(r["seed"], 7);
    assert_eq!(r["success_rate"], 1.0, "{rapier}");
    assert!(
        (r["median_cost"].as_f64().unwrap() - recorded).abs() < 0.1 * recorded,
        "{rapier}"
    );

    // A run on the rapier plant from a config whose URDF path is relative to it.
    let cfg_dir = tmp.path().join("cfg");
    std::fs::create_dir_all(&cfg_dir).unwrap();
    std::fs::copy(
        Path::new(ROOT).join("models/cartpole/cartpole.urdf"),
        cfg_dir.join("cartpole.urdf"),
    )
    .unwrap();
    let rapier_table =
        std::fs::read_to_string(Path::new(ROOT).join("models/cartpole/simulate-rapier.toml")).unwrap();
    let rcfg = cfg_dir.join("rapier.toml");
    std::fs::write(&rcfg, true_model_run_config(&rapier_table)).unwrap();
    let rrun = tmp.path().join("runs/rapier-seed1");
    ok(&ebpilco(&["run", s(&rcfg), "--out", s(&rrun)]));
    let r = report(&ok(&ebpilco(&["apply", s(&rrun), "--episodes", "2"])));
    assert_eq!(r["success_rate"], 1.0);
    // --resume still recognises the run's config.
    ok(&ebpilco(&["run", s(&rcfg), "--out", s(&rrun), "--resume"]));

    // Incomplete runs are reported, not averaged.
    let two = tmp.path().join("two.toml");
    std::fs::write(
        &two,
        true_model_run_config("[plant]\ntype = \"CartPoleOde\"\n").replace("trials = 1", "trials = 2"),
    )
    .unwrap();
    let partial = tmp.path().join("runs/two-seed5");
    ok(&ebpilco(&[
        "run",
        s(&two),
        "--seed",
        "5",
        "--out",
        s(&partial),
        "--max-trials",
        "1",
    ]));
    let md = ok(&ebpilco(&[
        "aggregate",
        s(&tmp.path().join("runs")),
        "--out",
        s(&tmp.path().join("agg")),
    ]));
    assert!(
        md.contains("Incomplete, left out: seed 5 (1 of 2 trials)"),
        "{md}"
    );
    assert!(md.contains("## true\n") && md.contains("## rapier\n"), "{md}");

    for (args, expected) in [
        (
            vec!["apply", s(&partial)],
            "the run is incomplete (1 of 2 trials)".to_string(),
        ),
        (
            vec!["apply", s(tmp.path())],
            format!("{}: no such file", tmp.path().join("config.toml").display()),
        ),
        (
            vec!["apply", s(&run), "--trial", "4"],
            "--trial 4: the run has trials 0 to 0".to_string(),
        ),
        (
            vec!["apply", s(&run), "--episodes", "0"],
            "--episodes must be positive".to_string(),
        ),
    ] {
        let err = stderr(&ebpilco(&args));
        assert!(err.contains(&expected), "{args:?}: {err}");
    }
}

/// Pids of the `ebpilco run` processes whose command line names a path under `dir`.
#[cfg(target_os = "linux")]
fn runs_writing_into(dir: &Path) -> Vec<u32> {
    let needle = s(dir);
    std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|entry| {
            let entry = entry.ok()?;
            let pid: u32 = entry.file_name().to_str()?.parse().ok()?;
            let cmdline = std::fs::read(entry.path().join("cmdline")).ok()?;
            let args: Vec<String> = cmdline
                .split(|b| *b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            (args.iter().any(|a| a == "run") && args.iter().any(|a| a.contains(needle))).then_some(pid)
        })
        .collect()
}

/// A `repeat` that is killed takes its running seed with it (the kernel signals
/// the child when its parent dies), so no run keeps writing into a folder that a
/// restarted `repeat` would resume.
#[cfg(target_os = "linux")]
#[test]
fn killing_repeat_stops_its_runs() {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // Full MC-PILCO: its first policy optimisation runs for minutes.
    let mut repeat = Command::new(env!("CARGO_BIN_EXE_ebpilco"))
        .args([
            "repeat",
            "models/cartpole/mc-pilco.toml",
            "--seeds",
            "1..=1",
            "--out",
            s(&out),
        ])
        .current_dir(ROOT)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let wait_until = |what: &str, done: &dyn Fn() -> bool| {
        let deadline = Instant::now() + Duration::from_secs(60);
        while !done() {
            assert!(Instant::now() < deadline, "{what}: {:?}", runs_writing_into(&out));
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    wait_until("the seed's run never started", &|| {
        !runs_writing_into(&out).is_empty()
    });
    repeat.kill().unwrap();
    repeat.wait().unwrap();
    wait_until("the run outlived its repeat", &|| {
        runs_writing_into(&out).is_empty()
    });
}

/// A repeat keeps running its seeds with the binary it was started from when that
/// file is replaced mid-repeat (as `cargo build` does): the second seed still runs
/// all its trials instead of starting the new file (here a script that exits 3).
#[cfg(target_os = "linux")]
#[test]
fn replacing_the_binary_mid_repeat_does_not_change_later_seeds() {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};
    let tmp = tempfile::tempdir().unwrap();
    let cfg = short_gp_ilqr(tmp.path());
    let exe = tmp.path().join("ebpilco-copy");
    std::fs::copy(env!("CARGO_BIN_EXE_ebpilco"), &exe).unwrap();
    let out = tmp.path().join("out");
    // A process another test forks while the copy's file is open for writing holds that
    // descriptor until it execs, and the copy cannot be executed meanwhile (ETXTBSY):
    // retry for a while instead of failing on the other test's timing.
    let spawn_deadline = Instant::now() + Duration::from_secs(30);
    let repeat = loop {
        let spawned = Command::new(&exe)
            .args([
                "repeat",
                s(&cfg),
                "--seeds",
                "1..=2",
                "--jobs",
                "1",
                "--out",
                s(&out),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn();
        match spawned {
            Err(e)
                if e.kind() == std::io::ErrorKind::ExecutableFileBusy && Instant::now() < spawn_deadline =>
            {
                std::thread::sleep(Duration::from_millis(10));
            }
            other => break other.unwrap(),
        }
    };
    // As soon as seed 1 has started, replace the file by one that cannot run a seed.
    let deadline = Instant::now() + Duration::from_secs(60);
    while !out.join("short/seed1/log.txt").exists() {
        assert!(Instant::now() < deadline, "seed 1 never started");
        std::thread::sleep(Duration::from_millis(2));
    }
    std::fs::remove_file(&exe).unwrap();
    std::fs::write(&exe, "#!/bin/sh\nexit 3\n").unwrap();
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755)).unwrap();
    let status = repeat.wait_with_output().unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let second = json(&out.join("short/seed2/summary.json"));
    assert_eq!(second["trials"].as_array().unwrap().len(), 3);
}

/// The committed run folders are what the docs' numbers come from: `aggregate` on
/// them (as the docs' commands run it) reproduces every committed summary, and the
/// README's results tables are those summaries' numbers.
#[test]
fn committed_aggregates_and_the_readme_tables_regenerate() {
    let root = Path::new(ROOT);
    let tmp = tempfile::tempdir().unwrap();
    let pretraining: Vec<String> = (1..=10)
        .map(|seed| format!("models/cartpole/results/repeat/eb-mc-pilco/seed{seed}"))
        .chain([
            "models/cartpole/results/repeat/eb-mc-pilco-mse".to_string(),
            "models/cartpole/results/repeat/eb-mc-pilco-nopretrain".to_string(),
        ])
        .collect();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["models/cartpole/results/repeat".into()],
            "models/cartpole/results/repeat",
        ),
        (pretraining, "models/cartpole/results/pretraining"),
        (
            vec!["models/cartpole/results/variants".into()],
            "models/cartpole/results/variants",
        ),
        (
            vec!["models/cartpole/results/rapier".into()],
            "models/cartpole/results/rapier",
        ),
        (vec!["models/pendubot/results".into()], "models/pendubot/results"),
        (
            vec!["models/double_cartpole/results".into()],
            "models/double_cartpole/results",
        ),
        (
            vec!["models/pendubot/variants/results".into()],
            "models/pendubot/variants/results",
        ),
    ];
    for (k, (inputs, committed)) in cases.iter().enumerate() {
        let out = tmp.path().join(format!("case{k}"));
        let mut args = vec!["aggregate"];
        args.extend(inputs.iter().map(String::as_str));
        args.extend(["--out", s(&out)]);
        ok(&ebpilco(&args));
        let committed = root.join(committed);
        // (assert! rather than assert_eq!: the summaries run to hundreds of KB)
        assert!(
            json(&out.join("summary.json")) == json(&committed.join("summary.json")),
            "{}: `ebpilco aggregate` on the committed runs gives another summary.json",
            committed.display()
        );
        let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
        assert!(
            md == std::fs::read_to_string(committed.join("summary.md")).unwrap(),
            "{}: `ebpilco aggregate` gives another summary.md:\n{md}",
            committed.display()
        );
    }

    // README rows `| label | k of n | x |` from the summaries' time-to-solve tables.
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let row = |summary: &str, method: &str| -> Vec<String> {
        let md = std::fs::read_to_string(root.join(summary).join("summary.md")).unwrap();
        let line = md
            .lines()
            .find(|l| l.starts_with(&format!("| {method} |")))
            .unwrap_or_else(|| panic!("{summary}: no row for {method}"));
        line.split('|').map(|c| c.trim().to_string()).collect()
    };
    for (label, method) in [
        ("EB-MC-PILCO", "eb-mc-pilco"),
        ("MC-PILCO", "mc-pilco"),
        ("GP-iLQR", "gp-ilqr"),
    ] {
        let cells = row("models/cartpole/results/repeat", method);
        let expected = format!("| {label} | {} | {} s |", cells[3].replace('/', " of "), cells[5]);
        assert!(readme.contains(&expected), "README lacks `{expected}`");
    }
    for (label, method) in [
        ("none", "eb-mc-pilco-nopretrain"),
        ("mse", "eb-mc-pilco-mse"),
        ("bayesian", "eb-mc-pilco"),
    ] {
        let cells = row("models/cartpole/results/pretraining", method);
        let expected = format!("| {label} | {} | {} |", cells[3].replace('/', " of "), cells[11]);
        assert!(readme.contains(&expected), "README lacks `{expected}`");
    }
}
