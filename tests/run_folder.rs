//! Run folders cannot be mixed or overwritten: one writer at a time (the lock dies
//! with its holder, even by SIGKILL), a fresh run only into an empty folder, a
//! resume only of the same config and seed, and `--overwrite` only of a run folder.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{ebpilco, stderr, stdout};

const CONFIG: &str = "models/cartpole/gp-ilqr.toml";

fn run(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["run", CONFIG, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    ebpilco(&args)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap()
}

#[test]
fn a_second_writer_is_refused_and_a_killed_writer_releases_the_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut first = Command::new(env!("CARGO_BIN_EXE_ebpilco"))
        .args(["run", CONFIG, "--out", out.to_str().unwrap()])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !out.join("config.toml").exists() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the first run never started"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    for extra in [&[][..], &["--resume"], &["--overwrite"]] {
        let err = stderr(&run(&out, extra));
        assert!(
            err.contains(&format!("is being written by process {}", first.id()))
                && err.contains("wait for it to finish or choose another --out"),
            "{extra:?}: {err}"
        );
    }
    first.kill().unwrap();
    first.wait().unwrap();
    // The kernel released the lock with the process: the run resumes.
    let text = stdout(&run(&out, &["--resume"]));
    assert!(text.contains("6 trial(s)"), "{text}");
}

#[test]
fn a_folder_holding_a_run_is_neither_mixed_nor_replaced_without_asking() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    stdout(&run(&out, &["--max-trials", "2"]));
    let before = read(&out.join("summary.json"));
    let trial0 = read(&out.join("trial_000/rollout.json"));

    // A fresh run of another seed, or of the same one, is refused: nothing changes.
    for seed in ["2", "1"] {
        let err = stderr(&run(&out, &["--seed", seed, "--max-trials", "1"]));
        assert!(
            err.contains("is not empty (it holds config.toml, summary.json, trial_000, trial_001)")
                && err.contains("--resume continues the run there"),
            "{err}"
        );
    }
    // A resume of another seed is refused.
    let err = stderr(&run(&out, &["--seed", "2", "--resume"]));
    assert!(err.contains("holds a run of another config or seed"), "{err}");
    assert_eq!(read(&out.join("summary.json")), before);
    assert_eq!(read(&out.join("trial_000/rollout.json")), trial0);

    // --overwrite replaces the run: seed 2's trials only.
    stdout(&run(&out, &["--seed", "2", "--max-trials", "1", "--overwrite"]));
    let summary: serde_json::Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    assert_eq!(summary["seed"], 2);
    assert_eq!(summary["trials"].as_array().unwrap().len(), 1);
    assert!(
        !out.join("trial_001").exists(),
        "seed 1's trial 2 was left behind"
    );

    // A resume of a folder with another run's config.toml but no complete trial (that
    // run was killed in its first trial) is refused too.
    std::fs::remove_file(out.join("trial_000/state.json")).unwrap();
    let err = stderr(&run(&out, &["--seed", "3", "--resume"]));
    assert!(err.contains("holds a run of another config or seed"), "{err}");

    // --overwrite refuses a folder that is not a run folder and deletes nothing.
    let mine = dir.path().join("mine");
    std::fs::create_dir_all(mine.join("data")).unwrap();
    std::fs::write(mine.join("config.toml"), "seed = 1\n").unwrap();
    let err = stderr(&run(&mine, &["--overwrite"]));
    assert!(err.contains("does not hold a run"), "{err}");
    assert!(mine.join("config.toml").exists() && mine.join("data").exists());
}
