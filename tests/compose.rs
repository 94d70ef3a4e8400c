//! Config composition through the CLI: `extends`, `--plant`, `--set`, `repeat --name`,
//! and run folders that hold the resolved config and a copy of the plant's URDF.

mod common;

use std::path::{Path, PathBuf};

use common::{ebpilco, stderr, stdout, write};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// One random trial of half a second: a run of a few milliseconds.
const TINY: &str = "[plant]\ntype = \"CartPoleOde\"\n\n[rollout]\nhorizon = 0.5\n\n\
                    [report_cost]\ntype = \"TipCost\"\npoint = \"tip\"\n\
                    target = [0.0, 0.0, 3.141592653589793, 0.0]\nwidth = 0.25\n\n\
                    [success]\nwindow = 0.25\n[[success.conditions]]\nstate = \"theta\"\n\
                    target_deg = 180.0\ntolerance_deg = 10.0\n\n\
                    [[stages]]\ntype = \"RandomExploration\"\ntrials = 1\n";

/// The variants in the repository resolve to the base with their one key changed.
#[test]
fn the_pretraining_variants_are_the_base_with_one_key_changed() {
    let tmp = tempfile::tempdir().unwrap();
    let base = read(&Path::new(ROOT).join("models/cartpole/eb-mc-pilco.toml"));
    assert_eq!(base.matches("method = \"bayesian\"").count(), 1);
    for method in ["mse", "none"] {
        let file = match method {
            "mse" => "models/cartpole/eb-mc-pilco-mse.toml",
            _ => "models/cartpole/eb-mc-pilco-nopretrain.toml",
        };
        let by_hand = write(
            tmp.path(),
            &format!("{method}.toml"),
            &base.replace("method = \"bayesian\"", &format!("method = \"{method}\"")),
        );
        let variant = stdout(&ebpilco(&["check", file]));
        assert!(variant.contains(&format!("method = \"{method}\"")), "{variant}");
        assert_eq!(variant, stdout(&ebpilco(&["check", s(&by_hand)])), "{file}");
        let set = format!("stages.3.method={method}");
        let from_set = stdout(&ebpilco(&[
            "check",
            "models/cartpole/eb-mc-pilco.toml",
            "--set",
            &set,
        ]));
        assert_eq!(variant, from_set);
    }
}

/// base < file < --plant < --set, with a base in another folder.
#[test]
fn check_prints_the_layers_in_order() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(tmp.path().join("bases")).unwrap();
    write(
        &tmp.path().join("bases"),
        "base.toml",
        &format!("seed = 4\n{}", TINY.replace("horizon = 0.5", "horizon = 1.0")),
    );
    let variant = write(
        tmp.path(),
        "variant.toml",
        "extends = \"bases/base.toml\"\nseed = 5\n[plant]\npole_length = 0.6\ncart_mass = 0.7\n",
    );
    let plant = write(
        tmp.path(),
        "plant.toml",
        "[plant]\ntype = \"CartPoleOde\"\npole_length = 0.8\n",
    );
    let text = stdout(&ebpilco(&["check", s(&variant)]));
    assert!(text.starts_with("seed = 5\n"), "{text}");
    assert!(
        text.contains("pole_length = 0.6\n") && text.contains("cart_mass = 0.7\n"),
        "{text}"
    );
    assert!(text.contains("horizon = 1.0\n"), "{text}");
    let text = stdout(&ebpilco(&[
        "check",
        s(&variant),
        "--plant",
        s(&plant),
        "--set",
        "rollout.horizon=0.5",
        "--set",
        "stages.1.trials=2",
    ]));
    // --plant replaced the whole table: the variant's cart_mass is gone.
    assert!(
        text.contains("pole_length = 0.8\n") && text.contains("cart_mass = 0.5\n"),
        "{text}"
    );
    assert!(
        text.contains("horizon = 0.5\n") && text.contains("trials = 2\n"),
        "{text}"
    );
    let text = stdout(&ebpilco(&[
        "check",
        s(&variant),
        "--plant",
        s(&plant),
        "--set",
        "plant.pole_length=0.9",
    ]));
    assert!(text.contains("pole_length = 0.9\n"), "{text}");
}

#[test]
fn errors_name_the_base_file_or_the_set_key() {
    let tmp = tempfile::tempdir().unwrap();
    write(
        tmp.path(),
        "base.toml",
        &TINY.replace(
            "type = \"CartPoleOde\"\n",
            "type = \"CartPoleOde\"\npole_mass = \"heavy\"\n",
        ),
    );
    let variant = write(tmp.path(), "variant.toml", "extends = \"base.toml\"\nseed = 2\n");
    let err = stderr(&ebpilco(&["check", s(&variant)]));
    assert!(
        err.contains("base.toml:3: table [plant] key `pole_mass`: invalid type: string \"heavy\""),
        "{err}"
    );
    let ok = write(tmp.path(), "ok.toml", &format!("seed = 1\n{TINY}"));
    for (set, expected) in [
        (
            "stages.1.trialz=3",
            "--set stages.1.trialz: table [[stages]] #1 key `trialz`: unknown field `trialz`",
        ),
        (
            "rollout.horizon=long",
            "--set rollout.horizon: table [rollout] key `horizon`: invalid type: string \"long\"",
        ),
        ("seed.x=1", "--set seed.x: `seed` holds an integer 1, not a table"),
        (
            "stages.2.trials=1",
            "--set stages.2.trials: there is no [[stages]] #2: the base has 1",
        ),
    ] {
        let err = stderr(&ebpilco(&["check", s(&ok), "--set", set]));
        assert!(err.contains(expected), "{set}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // Inside a plugin's sub-table (reported by the plugin at its stage's header).
    let err = stderr(&ebpilco(&[
        "check",
        "models/cartpole/mc-pilco.toml",
        "--set",
        "stages.2.optimizer.lrr=0.01",
    ]));
    assert!(
        err.contains("--set stages.2.optimizer.lrr: table [[stages]] #2 key `lrr`: unknown field `lrr`"),
        "{err}"
    );
    // plan and run take the same overrides.
    let err = stderr(&ebpilco(&[
        "plan",
        "models/cartpole/ilqr-true-model.toml",
        "--set",
        "optimizer.max_iterationz=1",
    ]));
    assert!(err.contains("--set optimizer.max_iterationz:"), "{err}");
    let err = stderr(&ebpilco(&["run", s(&ok), "--set", "seed=-1"]));
    assert!(err.contains("--set seed: key `seed`"), "{err}");
    let cycle = write(tmp.path(), "cycle.toml", "extends = \"cycle.toml\"\n");
    let err = stderr(&ebpilco(&["check", s(&cycle)]));
    assert!(
        err.contains("cycle.toml:1: key `extends`: extends cycle:"),
        "{err}"
    );
}

/// A run of a config whose base (in another folder) names the URDF relatively: the
/// run folder holds the resolved config with a copy of the URDF beside it, no
/// absolute path, and works after it is moved.
#[test]
fn a_run_folder_holds_the_resolved_config_and_its_urdf() {
    let tmp = tempfile::tempdir().unwrap();
    let robots = tmp.path().join("robots");
    std::fs::create_dir_all(&robots).unwrap();
    let urdf = read(&Path::new(ROOT).join("models/cartpole/cartpole.urdf"));
    write(&robots, "cartpole.urdf", &urdf);
    // The known-model iLQR swing-up on the URDF cart-pole, one short trial.
    let plant = read(&Path::new(ROOT).join("models/cartpole/simulate-rapier.toml"));
    let base = read(&Path::new(ROOT).join("models/cartpole/ilqr-true-model.toml"))
        .replace("[plant]\ntype = \"CartPoleOde\"\n", &plant)
        + "\n[[stages]]\ntype = \"IlqrExploration\"\ntrials = 1\nnoise = false\nrandom_first = false\n";
    assert!(base.contains("type = \"UrdfPlant\""));
    write(&robots, "base.toml", &base);
    std::fs::create_dir_all(tmp.path().join("exp")).unwrap();
    let variant = write(
        &tmp.path().join("exp"),
        "variant.toml",
        "extends = \"../robots/base.toml\"\nseed = 3\nrollout.horizon = 1.5\n",
    );
    let run = tmp.path().join("runs/variant");
    let set = ["--set", "optimizer.max_iterations=30"];
    let mut args = vec!["check", s(&variant)];
    args.extend(set);
    let check = stdout(&ebpilco(&args));
    let absolute = std::fs::canonicalize(robots.join("cartpole.urdf")).unwrap();
    let absolute = format!("urdf = \"{}\"", absolute.display());
    assert!(
        check.contains(&absolute) && check.contains("max_iterations = 30"),
        "{check}"
    );
    let mut args = vec!["run", s(&variant), "--out", s(&run)];
    args.extend(set);
    stdout(&ebpilco(&args));
    let config = read(&run.join("config.toml"));
    // The resolved config, with the URDF named relatively.
    let expected = check.replace(&absolute, "urdf = \"cartpole.urdf\"");
    assert_ne!(expected, check);
    assert_eq!(config.trim_end(), expected.trim_end());
    assert_eq!(read(&run.join("cartpole.urdf")), urdf);
    let root = std::fs::canonicalize(tmp.path()).unwrap();
    for file in ["config.toml", "summary.json"] {
        let text = read(&run.join(file));
        assert!(
            !text.contains(s(&root)) && !text.contains(s(tmp.path())),
            "{file}: {text}"
        );
    }

    let moved = tmp.path().join("elsewhere/moved");
    std::fs::create_dir_all(moved.parent().unwrap()).unwrap();
    std::fs::rename(&run, &moved).unwrap();
    std::fs::remove_dir_all(&robots).unwrap();
    let text = stdout(&ebpilco(&["apply", s(&moved), "--episodes", "1"]));
    assert!(
        text.contains("policy of trial 0 on the run's own plant"),
        "{text}"
    );
    // --resume from the folder's own config recognises it (nothing left to run).
    let again = stdout(&ebpilco(&[
        "run",
        s(&moved.join("config.toml")),
        "--out",
        s(&moved),
        "--resume",
    ]));
    assert!(again.contains("1 trial(s)"), "{again}");
}

fn tiny_config(dir: &Path) -> PathBuf {
    write(dir, "tiny.toml", TINY)
}

/// `repeat --name` with `--plant` and `--set` passed to every seed.
#[test]
fn repeat_names_the_method_folder_and_passes_the_overrides_on() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tiny_config(tmp.path());
    let out = tmp.path().join("out");
    let text = stdout(&ebpilco(&[
        "repeat",
        s(&cfg),
        "--seeds",
        "1,2",
        "--jobs",
        "1",
        "--out",
        s(&out),
        "--name",
        "tiny-rapier",
        "--plant",
        "models/cartpole/simulate-rapier.toml",
        "--set",
        "rollout.horizon=0.25",
    ]));
    assert!(text.contains("| tiny-rapier | 2 |"), "{text}");
    for seed in [1, 2] {
        let dir = out.join(format!("tiny-rapier/seed{seed}"));
        let config = read(&dir.join("config.toml"));
        assert!(
            config.contains("type = \"UrdfPlant\"")
                && config.contains("urdf = \"cartpole.urdf\"")
                && config.contains("horizon = 0.25"),
            "{config}"
        );
        assert!(config.contains(&format!("seed = {seed}\n")), "{config}");
        assert!(dir.join("cartpole.urdf").is_file());
        let log = read(&dir.join("log.txt"));
        assert!(
            log.contains(
                "\"--plant\" \"models/cartpole/simulate-rapier.toml\" \"--set\" \"rollout.horizon=0.25\""
            ),
            "{log}"
        );
        assert!(!read(&dir.join("summary.json")).contains(ROOT));
    }
    assert!(!out.join("tiny").exists());
    // Two runs under one name are refused before any work starts.
    let other = tmp.path().join("other");
    let err = stderr(&ebpilco(&[
        "repeat",
        s(&cfg),
        s(&cfg),
        "--seeds",
        "1",
        "--out",
        s(&other),
        "--name",
        "same",
    ]));
    assert!(err.contains("two runs are named same"), "{err}");
    let err = stderr(&ebpilco(&[
        "repeat",
        s(&cfg),
        "--seeds",
        "1",
        "--out",
        s(&other),
        "--name",
        "a/b",
    ]));
    assert!(
        err.contains("--name \"a/b\": must be a plain folder name"),
        "{err}"
    );
    assert!(!other.exists());
}
