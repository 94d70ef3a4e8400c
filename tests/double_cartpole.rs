//! The double cart-pole from its URDF and configs alone: a short EB-MC-PILCO run (a
//! random trial and one GP-iLQR trial of 1 s) learns from config into a run folder
//! that holds the URDF it used.

mod common;

use common::{ebpilco, stdout};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

#[test]
fn eb_mc_pilco_runs_two_short_trials_from_config() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut args = vec![
        "run",
        "models/double_cartpole/eb-mc-pilco.toml",
        "--max-trials",
        "2",
        "--out",
        out.to_str().unwrap(),
    ];
    for set in [
        "rollout.horizon=1.0",
        "success.window=0.5",
        "hand_over.window=0.5",
    ] {
        args.extend(["--set", set]);
    }
    let text = stdout(&ebpilco(&args));
    assert!(text.contains("2 trial(s)"), "{text}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let trials = summary["trials"].as_array().unwrap();
    let stages: Vec<&str> = trials.iter().map(|t| t["stage"].as_str().unwrap()).collect();
    assert_eq!(stages, ["RandomExploration", "IlqrExploration"]);
    assert!(
        trials[1]["hand_over"].is_boolean(),
        "the iLQR trial records [hand_over]"
    );
    for t in trials {
        // 20 steps (and the final state) of a cost in [0, 1].
        let cost = t["cost"].as_f64().unwrap();
        assert!(cost.is_finite() && (0.0..=21.0).contains(&cost), "{t}");
    }
    let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains("urdf = \"double_cartpole.urdf\""), "{config}");
    assert!(
        !config.contains(ROOT),
        "no absolute path in the run folder: {config}"
    );
    assert!(out.join("double_cartpole.urdf").is_file());
}
