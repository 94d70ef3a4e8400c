//! Output files: written through symlinks, streamed into devices, never one of the
//! command's inputs, and `run --overwrite` never deletes what the run reads.

mod common;

use std::path::Path;

use common::{ebpilco, stderr, stdout, write};

const PLANT: &str = "models/cartpole/simulate.toml";
const INPUTS: &str = "models/cartpole/inputs-sine.csv";

fn simulate(inputs: &Path, out: &Path) -> std::process::Output {
    ebpilco(&[
        "simulate",
        PLANT,
        "--inputs",
        inputs.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn an_output_that_is_an_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let original = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(INPUTS)).unwrap();
    let inputs = write(dir.path(), "inputs.csv", &original);
    let err = stderr(&simulate(&inputs, &inputs));
    assert!(
        err.contains("is also the command's input (--inputs") && err.contains("choose another output path"),
        "{err}"
    );
    // Another spelling of the same file, through a symlink.
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink("inputs.csv", &link).unwrap();
    stderr(&simulate(&inputs, &link));
    assert_eq!(std::fs::read_to_string(&inputs).unwrap(), original);

    let cfg = write(
        dir.path(),
        "gp.toml",
        "[plant]\ntype = \"CartPoleOde\"\n[model]\ntype = \"SpeedIntegrationGp\"\n",
    );
    let data = write(dir.path(), "data.csv", "not read");
    for (out, option) in [(&data, "--data"), (&cfg, "CONFIG")] {
        let err = stderr(&ebpilco(&[
            "model",
            "fit",
            cfg.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]));
        assert!(
            err.contains(&format!("is also the command's input ({option}")),
            "{err}"
        );
    }
    assert_eq!(std::fs::read_to_string(&data).unwrap(), "not read");
}

#[test]
fn outputs_go_through_symlinks_and_into_devices() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = Path::new(env!("CARGO_MANIFEST_DIR")).join(INPUTS);
    let target = dir.path().join("states.csv");
    let link = dir.path().join("latest.csv");
    std::os::unix::fs::symlink("states.csv", &link).unwrap();
    stdout(&simulate(&inputs, &link));
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert!(
        std::fs::read_to_string(&target)
            .unwrap()
            .starts_with("t,p,p_dot,theta,theta_dot\n")
    );

    stdout(&simulate(&inputs, Path::new("/dev/null")));
    assert!(
        !std::fs::metadata("/dev/null").unwrap().is_file(),
        "/dev/null was replaced"
    );
    // No temporary file is left beside any output.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
}

#[test]
fn overwrite_refuses_a_folder_holding_the_config_it_runs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    stdout(&ebpilco(&[
        "run",
        "models/pendubot/gp-ilqr.toml",
        "--max-trials",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]));
    let config = out.join("config.toml");
    let err = stderr(&ebpilco(&[
        "run",
        config.to_str().unwrap(),
        "--max-trials",
        "1",
        "--out",
        out.to_str().unwrap(),
        "--overwrite",
    ]));
    assert!(err.contains("which this run reads"), "{err}");
    assert!(config.exists() && out.join("pendubot.urdf").exists() && out.join("trial_000").exists());
}
