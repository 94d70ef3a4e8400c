//! The pendubot from its URDF and configs alone: a config without its task tables is
//! refused naming the table, and a short GP-iLQR run learns from config into a run
//! folder that holds the URDF it used.

mod common;

use std::path::Path;

use common::{ebpilco, stderr, stdout, write};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// One random trial.
const RANDOM_STAGE: &str = "[[stages]]\ntype = \"RandomExploration\"\ntrials = 1\n";

/// `models/pendubot/base.toml` without its `[table]` (and the sub-tables under it,
/// such as `[[success.conditions]]`), plus `stages`, written beside a copy of the URDF.
fn without_table(dir: &Path, table: &str, stages: &str) -> std::path::PathBuf {
    let base = std::fs::read_to_string(Path::new(ROOT).join("models/pendubot/base.toml")).unwrap();
    let mut text = String::new();
    let mut dropping = false;
    for line in base.lines() {
        if line.starts_with('[') {
            let name = line
                .trim_start_matches('[')
                .split([']', ' '])
                .next()
                .unwrap_or("");
            dropping = name == table || name.starts_with(&format!("{table}."));
        }
        if !dropping {
            text.push_str(line);
            text.push('\n');
        }
    }
    text.push('\n');
    text.push_str(stages);
    std::fs::copy(
        Path::new(ROOT).join("models/pendubot/pendubot.urdf"),
        dir.join("pendubot.urdf"),
    )
    .unwrap();
    write(dir, &format!("no-{table}.toml"), &text)
}

#[test]
fn a_config_without_its_task_tables_is_refused_naming_the_table() {
    let dir = tempfile::tempdir().unwrap();
    for table in ["success", "report_cost"] {
        let cfg = without_table(dir.path(), table, RANDOM_STAGE);
        let text = std::fs::read_to_string(&cfg).unwrap();
        assert!(!text.contains(&format!("[{table}]")), "{text}");
        let err = stderr(&ebpilco(&["check", cfg.to_str().unwrap()]));
        assert!(
            err.contains(&format!("missing field `{table}`")),
            "{table}: {err}"
        );
        assert!(
            !err.contains("table [plant]"),
            "the missing table is a top-level one: {err}"
        );
    }
}

#[test]
fn a_policy_stage_without_a_policy_is_refused_before_any_trial() {
    let dir = tempfile::tempdir().unwrap();
    let stages = format!(
        "{RANDOM_STAGE}\n[[stages]]\ntype = \"McPilcoTrials\"\ntrials = 1\n\
         [stages.cost]\ntype = \"TipCost\"\npoint = \"tip\"\ntarget = [3.14159, 0.0, 0.0, 0.0]\nwidth = 0.5\n"
    );
    let cfg = without_table(dir.path(), "policy", &stages);
    let out = dir.path().join("run");
    let err = stderr(&ebpilco(&[
        "run",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(
        err.contains("[[stages]] #2") && err.contains("McPilcoTrials: needs [policy]"),
        "{err}"
    );
    assert!(!out.join("trial_000").exists(), "refused before the first trial");
}

#[test]
fn gp_ilqr_learns_from_config_into_a_self_contained_run_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let text = stdout(&ebpilco(&[
        "run",
        "models/pendubot/gp-ilqr.toml",
        "--set",
        "rollout.horizon=1.5",
        "--set",
        "success.window=0.5",
        "--set",
        "stages.2.trials=2",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(text.contains("3 trial(s)"), "{text}");
    assert!(
        text.contains("TipCost"),
        "the table names the report cost: {text}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let trials = summary["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 3);
    for t in trials {
        let cost = t["cost"].as_f64().unwrap();
        // 30 steps of a cost in [0, 1].
        assert!(cost.is_finite() && (0.0..=31.0).contains(&cost), "{t}");
    }
    let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains("urdf = \"pendubot.urdf\""), "{config}");
    assert!(
        !config.contains(ROOT),
        "no absolute path in the run folder: {config}"
    );
    assert!(out.join("pendubot.urdf").is_file());
}

#[test]
fn eb_mc_pilco_learns_from_config_with_its_refined_replan() {
    // The pendubot EB config, shortened (1.5 s trials, one iLQR trial, one light
    // MC-PILCO trial): the pretraining replans on the refitted model and refines that
    // plan (`[stages.refine]`), and the first MC-PILCO trial books both.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut args = vec![
        "run",
        "models/pendubot/eb-mc-pilco.toml",
        "--out",
        out.to_str().unwrap(),
    ];
    for set in [
        "rollout.horizon=1.5",
        "success.window=0.5",
        "stages.2.trials=1",
        "stages.4.trials=1",
        "stages.4.particle_margin=0",
        "stages.4.optimizer.particles=10",
        "stages.4.optimizer.first_steps=5",
        "stages.4.optimizer.min_step=1",
        "stages.4.optimizer.window=2",
    ] {
        args.extend(["--set", set]);
    }
    let text = stdout(&ebpilco(&args));
    assert!(text.contains("3 trial(s)"), "{text}");
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("trial_002/metrics.json")).unwrap()).unwrap();
    let details = metrics["metrics"]["details"].as_array().unwrap();
    let get = |name: &str| {
        details
            .iter()
            .find(|d| d[0] == name)
            .and_then(|d| d[1].as_f64())
            .unwrap_or_else(|| panic!("no {name} in {details:?}"))
    };
    let (replan, refined) = (get("replan_cost"), get("refine_cost"));
    // Started from the replan's inputs, the refinement cannot end costlier on the model.
    assert!(
        refined.is_finite() && refined <= replan,
        "replan {replan}, refined {refined}"
    );
    assert!(get("refine_iterations") >= 1.0);
    assert!(get("pretrain_points") > 0.0);
}
