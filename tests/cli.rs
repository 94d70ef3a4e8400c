//! The `ebpilco` binary as a user drives it: simulate, check, and the errors for
//! bad configs, CSVs and arguments.

mod common;

use common::{CARTPOLE_TASK, ebpilco, stderr, stdout, write};

#[test]
fn simulate_writes_one_row_per_step_plus_the_start() {
    let dir = tempfile::tempdir().unwrap();
    let out_csv = dir.path().join("x.csv");
    for config in [
        "models/cartpole/simulate.toml",
        "models/cartpole/simulate-rapier.toml",
    ] {
        stdout(&ebpilco(&[
            "simulate",
            config,
            "--inputs",
            "models/cartpole/inputs-sine.csv",
            "--out",
            out_csv.to_str().unwrap(),
        ]));
        let text = std::fs::read_to_string(&out_csv).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "t,p,p_dot,theta,theta_dot", "{config}");
        assert_eq!(lines.len(), 1 + 61, "{config}: header + 61 states for 60 inputs");
        assert_eq!(lines[1], "0,0,0,0,0");
        assert!(lines[61].starts_with("3,"), "{}", lines[61]);
        let last: Vec<f64> = lines[61].split(',').map(|v| v.parse().unwrap()).collect();
        // The sine input pushes the cart about 13.5 m to the right.
        assert!((last[1] - 13.55).abs() < 0.05, "{config}: final p = {}", last[1]);
    }
}

#[test]
fn simulate_takes_x0_and_writes_to_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = write(dir.path(), "u.csv", "u\n0\n");
    let text = stdout(&ebpilco(&[
        "simulate",
        "models/cartpole/simulate.toml",
        "--inputs",
        inputs.to_str().unwrap(),
        "--x0",
        "-1,0,3.14,0",
    ]));
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[1], "0,-1,0,3.14,0");
}

#[test]
fn bad_csvs_name_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("force\n1\n", ":1: header is `force`, expected `u`"),
        ("u\n1\n2,3\n", ":3: expected 1 columns (u), found 2"),
        ("u\n1\nabc\n", ":3: column `u`: \"abc\" is not a number"),
        ("u\n1\n2\nNaN\n", ":4: column `u`: NaN is not a finite number"),
    ];
    for (i, (text, expected)) in cases.iter().enumerate() {
        let csv = write(dir.path(), &format!("bad{i}.csv"), text);
        let err = stderr(&ebpilco(&[
            "simulate",
            "models/cartpole/simulate.toml",
            "--inputs",
            csv.to_str().unwrap(),
        ]));
        assert!(err.contains(&format!("bad{i}.csv{expected}")), "{err}");
    }
    let err = stderr(&ebpilco(&[
        "simulate",
        "models/cartpole/simulate.toml",
        "--inputs",
        "/no/such.csv",
    ]));
    assert!(err.contains("/no/such.csv: cannot read the file"), "{err}");
    let err = stderr(&ebpilco(&[
        "simulate",
        "models/cartpole/simulate.toml",
        "--inputs",
        "models/cartpole/inputs-sine.csv",
        "--x0",
        "0,0,x,0",
    ]));
    assert!(
        err.contains("--x0: entry 3 (\"x\") is not a finite number"),
        "{err}"
    );
}

#[test]
fn check_prints_the_resolved_config() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write(
        dir.path(),
        "c.toml",
        &format!("[plant]\ntype = \"CartPoleOde\"\npole_length = 0.6\n{CARTPOLE_TASK}"),
    );
    let text = stdout(&ebpilco(&["check", cfg.to_str().unwrap()]));
    assert!(text.contains("pole_length = 0.6\n"), "{text}");
    assert!(
        text.contains("cart_mass = 0.5\n") && text.contains("substeps = 50\n"),
        "{text}"
    );
    // The printed config is itself a valid config that gives the same output.
    let again = write(dir.path(), "again.toml", &text);
    assert_eq!(stdout(&ebpilco(&["check", again.to_str().unwrap()])), text);
}

#[test]
fn bad_configs_name_file_line_table_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "[plant]\ntype = \"CartPoleRapier\"\n",
            ":2: table [plant] key `type`: unknown variant `CartPoleRapier`",
        ),
        (
            "[plant]\nfriction = 0.1\n",
            ":1: table [plant] key `type`: missing field `type`",
        ),
        (
            "[plant]\ntype = \"CartPoleOde\"\nmass_cart = 1.0\n",
            ":3: table [plant] key `mass_cart`: unknown field",
        ),
        (
            "[plant]\ntype = \"CartPoleOde\"\ndt = 0.05\npole_mass = \"heavy\"\n",
            ":4: table [plant] key `pole_mass`: invalid type: string \"heavy\", expected f64",
        ),
        (
            "[plant]\ntype = \"CartPoleOde\"\nsubsteps = 0\n",
            ":3: table [plant] key `substeps`: must be between 1 and 100000, got 0",
        ),
        (
            "seeed = 1\n[plant]\ntype = \"CartPoleOde\"\n",
            ":1: key `seeed`: unknown field `seeed`",
        ),
        ("[plant\ntype = 1\n", ":1:"),
    ];
    for (i, (text, expected)) in cases.iter().enumerate() {
        let cfg = write(dir.path(), &format!("bad{i}.toml"), text);
        let err = stderr(&ebpilco(&["check", cfg.to_str().unwrap()]));
        assert!(err.contains(&format!("bad{i}.toml{expected}")), "case {i}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn model_fit_then_predict_from_csv_files() {
    use ebpilco::api::Plant;
    let dir = tempfile::tempdir().unwrap();
    let mut plant = ebpilco::plants::CartPoleOde::default();
    let data = ebpilco::synthetic::random_rollouts(&mut plant, 1, 60, 0.01, 0.01, 3).unwrap();
    let table = ebpilco::model_io::transitions_table(&plant.spec(), &data);
    assert_eq!(table.header[..5], ["p", "p_dot", "theta", "theta_dot", "u"]);
    assert_eq!(table.header[5], "next_p");
    let csv = write(dir.path(), "transitions.csv", &table.to_csv());
    let cfg = write(
        dir.path(),
        "gp.toml",
        "[plant]\ntype = \"CartPoleOde\"\n[model]\ntype = \"SpeedIntegrationGp\"\n[model.sod]\nthreshold = 0.5\n",
    );
    let model = dir.path().join("model.json");
    let text = stdout(&ebpilco(&[
        "model",
        "fit",
        cfg.to_str().unwrap(),
        "--data",
        csv.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
    ]));
    assert!(
        text.contains("delta p_dot:") && text.contains("delta theta_dot:"),
        "{text}"
    );
    assert!(text.contains("lengthscale[sin(theta)]"), "{text}");
    let x = write(
        dir.path(),
        "x.csv",
        "p,p_dot,theta,theta_dot,u\n0,0,0.1,0,1\n0.2,-0.5,3.0,1.0,-4\n",
    );
    let p = stdout(&ebpilco(&[
        "model",
        "predict",
        model.to_str().unwrap(),
        "--inputs",
        x.to_str().unwrap(),
    ]));
    let lines: Vec<&str> = p.lines().collect();
    assert_eq!(
        lines[0],
        "mean_p,var_p,mean_p_dot,var_p_dot,mean_theta,var_theta,mean_theta_dot,var_theta_dot"
    );
    assert_eq!(lines.len(), 3);
    let row: Vec<f64> = lines[1].split(',').map(|v| v.parse().unwrap()).collect();
    assert!(row.iter().all(|v| v.is_finite()) && row[3] > 0.0, "{row:?}");
    // Bad inputs: wrong header, a model file that is not a model, a data file with a NaN.
    let bad = write(dir.path(), "bad.csv", "p,p_dot,theta,u\n0,0,0,0\n");
    let err = stderr(&ebpilco(&[
        "model",
        "predict",
        model.to_str().unwrap(),
        "--inputs",
        bad.to_str().unwrap(),
    ]));
    assert!(err.contains("bad.csv:1: header is `p,p_dot,theta,u`"), "{err}");
    let err = stderr(&ebpilco(&[
        "model",
        "predict",
        cfg.to_str().unwrap(),
        "--inputs",
        x.to_str().unwrap(),
    ]));
    assert!(
        err.contains("gp.toml:1:") && err.contains("not a fitted model"),
        "{err}"
    );
    let mut rows = table.to_csv();
    rows.push_str("0,0,0,0,NaN,0,0,0,0\n");
    let nan = write(dir.path(), "nan.csv", &rows);
    let err = stderr(&ebpilco(&[
        "model",
        "fit",
        cfg.to_str().unwrap(),
        "--data",
        nan.to_str().unwrap(),
        "--out",
        "/dev/null",
    ]));
    assert!(
        err.contains("nan.csv:62: column `u`: NaN is not a finite number"),
        "{err}"
    );
}

#[test]
fn fixed_hyperparameters_come_from_the_config() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write(
        dir.path(),
        "fixed.toml",
        &format!(
            "[plant]\ntype = \"CartPoleOde\"\n[model]\ntype = \"FullStateGp\"\ntrain = false\n\
             lengthscales = [1.0, 2.0, 3.0, 1.0, 1.0, 4.0]\nsignal_std = 0.5\nnoise_std = 0.01\n{CARTPOLE_TASK}"
        ),
    );
    let text = stdout(&ebpilco(&["check", cfg.to_str().unwrap()]));
    assert!(
        text.contains("train = false") && text.contains("signal_std = 0.5"),
        "{text}"
    );
    let bad = write(
        dir.path(),
        "bad.toml",
        &format!(
            "[plant]\ntype = \"CartPoleOde\"\n[model]\ntype = \"FullStateGp\"\ntrain = false\n{CARTPOLE_TASK}"
        ),
    );
    let err = stderr(&ebpilco(&["check", bad.to_str().unwrap()]));
    assert!(
        err.contains("table [model]") && err.contains("train = false needs lengthscales"),
        "{err}"
    );
}

/// `run --log-every N` keeps a line per N solver iterations and every phase message
/// on stderr (here GP fitting and iLQR of a two-trial GP-iLQR run).
#[test]
fn run_log_every_prints_solver_progress_to_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let result = ebpilco(&[
        "run",
        "models/cartpole/gp-ilqr.toml",
        "--out",
        out.to_str().unwrap(),
        "--max-trials",
        "2",
        "--log-every",
        "50",
    ]);
    let text = String::from_utf8_lossy(&result.stderr).to_string();
    assert!(result.status.success(), "{text}");
    assert!(text.contains("trial 2 of 6: IlqrExploration"), "{text}");
    assert!(text.contains("ilqr") && text.contains("iteration 50 "), "{text}");
    assert!(text.contains("lbfgs GP"), "{text}");
}

/// Output into a pipe whose reader has gone (`ebpilco simulate ... | head -1`) ends
/// the process quietly by SIGPIPE, as any Unix tool, never with a panic.
#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_output_quietly() {
    use std::io::Read as _;
    use std::os::unix::process::ExitStatusExt as _;
    use std::process::{Command, Stdio};
    let dir = tempfile::tempdir().unwrap();
    // 100 000 steps: megabytes of CSV, far beyond a pipe's buffer.
    let inputs = write(dir.path(), "u.csv", &format!("u\n{}", "0.5\n".repeat(100_000)));
    let mut child = Command::new(env!("CARGO_BIN_EXE_ebpilco"))
        .args(["simulate", "models/cartpole/simulate.toml", "--inputs"])
        .arg(&inputs)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 64];
    stdout.read_exact(&mut first).unwrap();
    drop(stdout);
    let mut err = String::new();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    let status = child.wait().unwrap();
    assert!(!err.contains("panicked") && !err.contains("Broken pipe"), "{err}");
    assert_eq!(status.signal(), Some(libc::SIGPIPE), "{status:?}: {err}");
}

/// `check` prints settings only: the stages' runtime state (plans made, the current
/// noise decay, trials done) is not part of a config, and a config cannot set it.
#[test]
fn check_prints_settings_not_runtime_state() {
    let text = stdout(&ebpilco(&["check", "models/cartpole/eb-mc-pilco.toml"]));
    assert!(text.contains("type = \"IlqrExploration\"") && text.contains("type = \"McPilcoTrials\""));
    for key in ["plans_made", "last_mean_variance", "done ="] {
        assert!(!text.contains(key), "{key} in\n{text}");
    }
    let err = stderr(&ebpilco(&[
        "check",
        "models/cartpole/gp-ilqr.toml",
        "--set",
        "stages.2.plans_made=3",
    ]));
    assert!(
        err.contains("plans_made") && err.contains("unknown field"),
        "{err}"
    );
}

/// `--set ~KEY` deletes a table the config wrote, so the default (here: the exact GP,
/// no subset of data) is what `check` resolves; a key that is not there is named.
#[test]
fn set_tilde_restores_a_default() {
    let cfg = "models/cartpole/eb-mc-pilco.toml";
    assert!(stdout(&ebpilco(&["check", cfg])).contains("[model.sod]"));
    let text = stdout(&ebpilco(&["check", cfg, "--set", "~model.sod"]));
    assert!(!text.contains("sod") && text.contains("[model]"), "{text}");
    let err = stderr(&ebpilco(&["check", cfg, "--set", "~model.sod.width"]));
    assert!(
        err.contains("--set ~model.sod.width") && err.contains("`sod` has no `width`"),
        "{err}"
    );
}

/// `rollout.x0_var` takes one variance or one per state: equal per-state values replay
/// exactly the episodes of the single value, a zero variance pins that entry, and a
/// wrong count or type is named.
#[test]
fn the_initial_variance_is_one_value_or_one_per_state() {
    let run = "models/pendubot/results/gp-ilqr/seed1";
    let replay = |set: &str| {
        let out = stdout(&ebpilco(&["apply", run, "--episodes", "3", "--set", set]));
        let line = out.lines().last().unwrap().to_string();
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        v["costs"].clone()
    };
    let same = replay("rollout.x0_var=0.0004");
    assert_eq!(same, replay("rollout.x0_var=[0.0004, 0.0004, 0.0004, 0.0004]"));
    assert_ne!(same, replay("rollout.x0_var=[0.0004, 0.0, 0.0004, 0.0004]"));
    for (value, message) in [
        ("[0.0004, 0.0004]", "rollout.x0_var: expected 4 values, got 2"),
        ("\"wide\"", "a variance (a number) or one variance per state"),
        (
            "[0.0004, -1.0, 0.0004, 0.0004]",
            "a variance must be a finite number ≥ 0, got -1",
        ),
    ] {
        let err = stderr(&ebpilco(&[
            "check",
            "models/pendubot/gp-ilqr.toml",
            "--set",
            &format!("rollout.x0_var={value}"),
        ]));
        assert!(err.contains(message), "{value}: {err}");
    }
}
