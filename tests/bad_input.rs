//! Bad input gets a clear error naming what is wrong, and harmless oddities (a
//! byte-order mark) are accepted.

mod common;

use common::{ebpilco, stderr, stdout, write};

const PLANT: &str = "models/cartpole/simulate.toml";

#[test]
fn a_state_driven_beyond_floating_point_range_is_an_error_not_nan_rows() {
    let err = stderr(&ebpilco(&[
        "simulate",
        PLANT,
        "--inputs",
        "models/cartpole/inputs-sine.csv",
        "--x0",
        "0,0,1e300,1e300",
    ]));
    assert!(
        err.contains("the state is not finite after step 1 (t = 0.05 s)"),
        "{err}"
    );
}

#[test]
fn a_byte_order_mark_before_a_csv_header_is_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let plain = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/cartpole/inputs-sine.csv"),
    )
    .unwrap();
    let with_bom = write(dir.path(), "bom.csv", &format!("\u{feff}{plain}"));
    let a = stdout(&ebpilco(&[
        "simulate",
        PLANT,
        "--inputs",
        "models/cartpole/inputs-sine.csv",
    ]));
    let b = stdout(&ebpilco(&[
        "simulate",
        PLANT,
        "--inputs",
        with_bom.to_str().unwrap(),
    ]));
    assert_eq!(a, b);
}

#[test]
fn check_names_the_one_broken_key() {
    for (set, expected) in [
        (
            "stages.4.optimizer.lr_min=0.1",
            "McPilco.lr_min: must be > 0 and ≤ lr, got 0.1 (lr 0.0002)",
        ),
        (
            "stages.4.optimizer.alpha=1.0",
            "McPilco.alpha: must be in (0, 1), got 1",
        ),
        (
            "stages.4.optimizer.backtrack_ratio=0.5",
            "McPilco.backtrack_ratio: must be 0 (off) or a finite number > 1",
        ),
        (
            "stages.4.particle_margin=-1.0",
            "McPilcoTrials.particle_margin: must be a finite number ≥ 0 (s), got -1",
        ),
        (
            "stages.2.decay_factor=1.5",
            "IlqrExploration.decay_factor: must be in (0, 1], got 1.5",
        ),
        (
            "stages.2.offset=nan",
            "IlqrExploration.offset: must be a finite number, got NaN",
        ),
        (
            "stages.2.decay=nan",
            "IlqrExploration.decay: must be a finite number ≥ 0, got NaN",
        ),
        (
            "stages.3.bayesian.logdet_weight=-1.0",
            "bayesian.logdet_weight: must be a finite number > 0, got -1",
        ),
        (
            "stages.3.replan_margin=-0.5",
            "PretrainPolicy.replan_margin: must be a finite number ≥ 0 (s), got -0.5",
        ),
        (
            "stages.3.refine={type=\"Ilqr\",r_unsquashed=[0.01,0.01]}",
            "PretrainPolicy.refine: r_unsquashed: has 2 entries for 1 inputs",
        ),
        (
            "stages.3.refine.squash=false",
            "PretrainPolicy.refine: must squash as the experiment's [optimizer] does (its `squash` setting: true, the refinement's: false)",
        ),
        (
            "stages.3.relabel={copies=0,var=0.01}",
            "PretrainPolicy.relabel.copies: must be at least 1",
        ),
        (
            "stages.3.relabel={copies=2,var=[0.01,-0.1,0.01,0.1]}",
            "PretrainPolicy.relabel.var: a variance must be a finite number ≥ 0, got -0.1",
        ),
        // Settings that only the plant's spec can check, refused on load rather
        // than at the first fit, plan or policy initialisation of a run.
        ("policy.basis=0", "[policy]: basis: must be at least 1"),
        (
            "optimizer.r_unsquashed=[-1.0]",
            "[optimizer]: r_unsquashed: entries must be finite and non-negative, got -1",
        ),
        (
            "optimizer.r_unsquashed=[0.01,0.01]",
            "[optimizer]: r_unsquashed: has 2 entries for 1 inputs",
        ),
        (
            "model.lengthscales=[1.0,1.0]",
            "[model]: lengthscales: the model has 7 GP features, 2 lengthscales were given",
        ),
        (
            "model.optimizer={method=\"lbfgs\",line_search=\"wolfe\"}",
            "unknown variant `wolfe`, expected `armijo` or `strong_wolfe`",
        ),
        (
            "model.lengthscales=[nan,1.0,1.0,1.0,1.0,1.0,1.0]",
            "`lengthscales`: expected f64, got a NaN, an infinity or null (numbers here must be finite)",
        ),
    ] {
        let err = stderr(&ebpilco(&[
            "check",
            "models/pendubot/eb-mc-pilco.toml",
            "--set",
            set,
        ]));
        assert!(err.contains(expected), "{set}: {err}");
        assert!(!err.contains("particles ≥ 1"), "every rule listed: {err}");
    }
}

#[test]
fn a_truncated_resume_state_names_its_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "run",
            "models/cartpole/gp-ilqr.toml",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        ebpilco(&args)
    };
    stdout(&run(&["--max-trials", "2"]));
    let state = out.join("trial_001/state.json");
    let text = std::fs::read_to_string(&state).unwrap();
    std::fs::write(&state, &text[..text.len() / 2]).unwrap();
    let err = stderr(&run(&["--resume"]));
    assert!(
        err.contains("trial_001/state.json") && err.contains("trial 2's resume state is unreadable"),
        "{err}"
    );
}

#[test]
fn check_refuses_a_learning_stage_with_no_trial_before_it() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/pendubot/base.toml");
    let config = write(
        dir.path(),
        "first.toml",
        &format!(
            "extends = {:?}\n[[stages]]\ntype = \"IlqrExploration\"\ntrials = 2\n",
            base.display().to_string()
        ),
    );
    let err = stderr(&ebpilco(&["check", config.to_str().unwrap()]));
    assert!(
        err.contains("[[stages]] #1: IlqrExploration fits the [model] on the trials before it, but no stage before it runs a trial"),
        "{err}"
    );
}

#[test]
fn plan_refuses_a_missing_output_folder_before_it_plans() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("missing/plan.csv");
    let err = stderr(&ebpilco(&[
        "plan",
        "models/cartpole/ilqr-true-model.toml",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(
        err.contains("plan.csv: cannot be written: its folder")
            && err.contains("does not exist; create it first"),
        "{err}"
    );
    assert_eq!(
        err.matches("does not exist").count(),
        1,
        "the cause is said once: {err}"
    );
}
