//! Sizes are checked before the work: settings whose memory need exceeds any machine
//! are refused by `check` with the estimate, and loops end at their limit.

mod common;

use std::time::{Duration, Instant};

use common::{ebpilco, stderr, stdout};

#[test]
fn settings_beyond_the_machine_are_refused_by_check_with_the_estimate() {
    for (set, expected) in [
        (
            "stages.4.optimizer.particles=1000000000000",
            "McPilco.particles: a rollout of 1000000000000 particles needs about 288.0 TB",
        ),
        (
            "rollout.horizon=1e12",
            "rollout.horizon: a trial of 20000000000000 steps needs about",
        ),
    ] {
        let err = stderr(&ebpilco(&[
            "check",
            "models/pendubot/eb-mc-pilco.toml",
            "--set",
            set,
        ]));
        assert!(
            err.contains(expected) && err.contains("more than this machine's"),
            "{set}: {err}"
        );
    }
}

#[test]
fn a_run_stops_at_max_trials_whatever_the_stages_hold() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let start = Instant::now();
    let text = stdout(&ebpilco(&[
        "run",
        "models/cartpole/gp-ilqr.toml",
        "--set",
        "stages.2.trials=100000000000",
        "--max-trials",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(text.contains("2 trial(s)"), "{text}");
    assert!(start.elapsed() < Duration::from_secs(120));
}

#[test]
fn a_huge_seed_range_is_refused_at_once() {
    let start = Instant::now();
    let err = stderr(&ebpilco(&[
        "repeat",
        "models/cartpole/gp-ilqr.toml",
        "--seeds",
        "1..=100000000",
    ]));
    assert!(err.contains("lists more than 1000000 seeds"), "{err}");
    assert!(start.elapsed() < Duration::from_secs(10));
}
