//! Merge rules, origins and errors of config composition.

use super::*;
use serde::Deserialize;

inventory::submit!(crate::registry::PathKeys {
    name: "TestPathPlant",
    keys: &["file"],
});

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).unwrap();
    }
    std::fs::write(&path, text).unwrap();
    path
}

fn doc(path: &Path, overrides: &Overrides) -> Table {
    compose(path, overrides).unwrap().document().clone()
}

fn err(path: &Path, overrides: &Overrides) -> ConfigError {
    compose(path, overrides).unwrap_err()
}

fn set(args: &[&str]) -> Overrides {
    Overrides {
        plant: None,
        set: args.iter().map(|a| a.to_string()).collect(),
    }
}

fn at<'a>(doc: &'a Table, path: &str) -> &'a Value {
    let mut parts = path.split('.');
    let mut v = &doc[parts.next().unwrap()];
    for p in parts {
        v = match p.parse::<usize>() {
            Ok(i) => &v.as_array().unwrap()[i],
            Err(_) => &v.as_table().unwrap()[p],
        };
    }
    v
}

const BASE: &str = "seed = 1\nname = \"base\"\n\n[plant]\ntype = \"A\"\nmass = 1.0\nlength = 2.0\n\n\
                    [[stages]]\ntype = \"S1\"\ntrials = 1\n\n[[stages]]\ntype = \"S2\"\ntrials = 2\n\
                    [stages.optimizer]\nlr = 0.01\nsteps = 10\n";

#[test]
fn override_order_is_base_file_plant_set() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "base.toml", BASE);
    let variant = write(
        dir.path(),
        "variant.toml",
        "extends = \"base.toml\"\nname = \"variant\"\nseed = 2\n[plant]\nmass = 3.0\n",
    );
    let plant = write(
        dir.path(),
        "plant.toml",
        "seed = 99\n[plant]\ntype = \"B\"\nmass = 4.0\n",
    );
    let d = doc(&variant, &Overrides::default());
    assert_eq!(at(&d, "name").as_str(), Some("variant"));
    assert_eq!(at(&d, "seed").as_integer(), Some(2));
    // Tables merge key by key: the base's length stays, the file's mass wins.
    assert_eq!(at(&d, "plant.mass").as_float(), Some(3.0));
    assert_eq!(at(&d, "plant.length").as_float(), Some(2.0));
    assert!(!d.contains_key("extends"));

    let both = Overrides {
        plant: Some(plant),
        set: vec!["plant.mass=5.0".into(), "seed=3".into()],
    };
    let d = doc(&variant, &both);
    // --plant replaces the whole table (no length), and only the table (seed 99 unused).
    assert_eq!(at(&d, "plant.type").as_str(), Some("B"));
    assert!(at(&d, "plant").as_table().unwrap().get("length").is_none());
    assert_eq!(at(&d, "plant.mass").as_float(), Some(5.0));
    assert_eq!(at(&d, "seed").as_integer(), Some(3));
    let plant_only = Overrides { set: vec![], ..both };
    assert_eq!(
        at(&doc(&variant, &plant_only), "plant.mass").as_float(),
        Some(4.0)
    );
}

#[test]
fn chains_of_extends_across_folders() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "common/root.toml",
        "seed = 7\nname = \"root\"\nlevel = 0\n",
    );
    write(
        dir.path(),
        "common/mid.toml",
        "extends = \"root.toml\"\nlevel = 1\n",
    );
    let top = write(
        dir.path(),
        "top/top.toml",
        "extends = \"../common/mid.toml\"\nname = \"top\"\n",
    );
    let d = doc(&top, &Overrides::default());
    assert_eq!(at(&d, "seed").as_integer(), Some(7));
    assert_eq!(at(&d, "level").as_integer(), Some(1));
    assert_eq!(at(&d, "name").as_str(), Some("top"));
}

#[test]
fn a_cycle_names_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let a = write(dir.path(), "a.toml", "extends = \"b.toml\"\n");
    write(dir.path(), "b.toml", "seed = 1\nextends = \"a.toml\"\n");
    let e = err(&a, &Overrides::default());
    assert!(e.file.ends_with("b.toml"), "{e}");
    assert_eq!((e.line, e.key.as_deref()), (Some(2), Some("extends")));
    assert!(
        e.message.contains("extends cycle:")
            && e.message.contains("a.toml -> ")
            && e.message.contains("b.toml -> ")
            && e.message.ends_with("a.toml"),
        "{e}"
    );
    let own = write(dir.path(), "own.toml", "extends = \"own.toml\"\n");
    assert!(err(&own, &Overrides::default()).message.contains("extends cycle"));
    let missing = write(dir.path(), "m.toml", "extends = \"nope.toml\"\n");
    let e = err(&missing, &Overrides::default());
    assert!(
        e.file.ends_with("nope.toml") && e.message.contains("cannot read the config file"),
        "{e}"
    );
    assert!(e.message.contains("m.toml extends"), "{e}");
    let number = write(dir.path(), "n.toml", "extends = 3\n");
    assert!(
        err(&number, &Overrides::default())
            .message
            .contains("got integer")
    );
}

#[test]
fn stages_are_overridden_by_their_1_based_number() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "base.toml", BASE);
    let variant = write(
        dir.path(),
        "v.toml",
        "extends = \"base.toml\"\nstages.1.trials = 5\n[stages.2.optimizer]\nlr = 0.5\n",
    );
    let d = doc(&variant, &Overrides::default());
    assert_eq!(at(&d, "stages.0.trials").as_integer(), Some(5));
    assert_eq!(at(&d, "stages.0.type").as_str(), Some("S1"));
    assert_eq!(at(&d, "stages.1.optimizer.lr").as_float(), Some(0.5));
    assert_eq!(at(&d, "stages.1.optimizer.steps").as_integer(), Some(10));
    assert_eq!(at(&d, "stages").as_array().unwrap().len(), 2);

    let past = write(
        dir.path(),
        "past.toml",
        "extends = \"base.toml\"\n\n[stages.3]\ntrials = 1\n",
    );
    let e = err(&past, &Overrides::default());
    assert!(e.file.ends_with("past.toml"), "{e}");
    assert_eq!(e.line, Some(3), "{e}");
    assert_eq!(e.key.as_deref(), Some("stages.3"));
    assert!(
        e.message
            .contains("there is no [[stages]] #3: the base has 2 (numbered from 1, #1 to #2)"),
        "{e}"
    );
    let zero = write(
        dir.path(),
        "zero.toml",
        "extends = \"base.toml\"\nstages.0.trials = 1\n",
    );
    assert!(
        err(&zero, &Overrides::default())
            .message
            .contains("no [[stages]] #0")
    );
    let word = write(
        dir.path(),
        "word.toml",
        "extends = \"base.toml\"\nstages.last.trials = 1\n",
    );
    assert!(err(&word, &Overrides::default()).message.contains("1-based"));

    // A whole [[stages]] array replaces the base's.
    let full = write(
        dir.path(),
        "full.toml",
        "extends = \"base.toml\"\n[[stages]]\ntype = \"S9\"\ntrials = 9\n",
    );
    let d = doc(&full, &Overrides::default());
    assert_eq!(at(&d, "stages").as_array().unwrap().len(), 1);
    assert_eq!(at(&d, "stages.0.type").as_str(), Some("S9"));
    assert!(at(&d, "stages.0").as_table().unwrap().get("optimizer").is_none());
}

#[test]
fn set_values_parse_as_toml_else_as_bare_strings() {
    let dir = tempfile::tempdir().unwrap();
    let base = write(dir.path(), "base.toml", BASE);
    let d = doc(
        &base,
        &set(&[
            "seed=3",
            "plant.mass=0.25",
            "plant.on=true",
            "plant.q=[1.0, 2.5]",
            "plant.urdf=robot.urdf",
            "name=\"quoted\"",
            "plant.note=two words",
            "stages.2.optimizer.lr=1e-3",
            "stages.2.optimizer.new.deep=1",
            "plant.q.2=7.0",
        ]),
    );
    assert_eq!(at(&d, "seed"), &Value::Integer(3));
    assert_eq!(at(&d, "plant.mass"), &Value::Float(0.25));
    assert_eq!(at(&d, "plant.on"), &Value::Boolean(true));
    assert_eq!(
        at(&d, "plant.q"),
        &Value::Array(vec![Value::Float(1.0), Value::Float(7.0)])
    );
    assert_eq!(at(&d, "plant.urdf").as_str(), Some("robot.urdf"));
    assert_eq!(at(&d, "name").as_str(), Some("quoted"));
    assert_eq!(at(&d, "plant.note").as_str(), Some("two words"));
    assert_eq!(at(&d, "stages.1.optimizer.lr"), &Value::Float(1e-3));
    assert_eq!(at(&d, "stages.1.optimizer.new.deep"), &Value::Integer(1));
    // A value that would smuggle in a second key stays a string.
    assert_eq!(parse_value("1\nx = 2"), Value::String("1\nx = 2".into()));
}

#[test]
fn bad_set_keys_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let base = write(dir.path(), "base.toml", BASE);
    let cases = [
        (
            "seed.x=1",
            "--set seed.x",
            "`seed` holds an integer 1, not a table",
        ),
        (
            "stages.3.trials=1",
            "--set stages.3.trials",
            "there is no [[stages]] #3",
        ),
        ("plant..mass=1", "--set plant..mass", "none of them empty"),
        ("seed", "--set seed", "expected KEY=VALUE"),
    ];
    for (arg, file, message) in cases {
        let e = err(&base, &set(&[arg]));
        assert_eq!(e.file, PathBuf::from(file), "{e}");
        assert!(e.message.contains(message), "{arg}: {e}");
        assert_eq!(e.line, None);
    }
}

#[test]
fn set_tilde_deletes_what_the_layers_below_wrote() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "base.toml", BASE);
    let variant = write(
        dir.path(),
        "variant.toml",
        "extends = \"base.toml\"\n[plant]\nmass = 3.0\n[stages.2.optimizer]\nlr = 0.5\n",
    );
    // A key the variant wrote goes, whatever the base said; so does a whole table,
    // and a key inside an array element (1-based); later assignments see the result.
    let d = doc(
        &variant,
        &set(&["~plant.mass", "~stages.2.optimizer.steps", "~name", "name=again"]),
    );
    assert!(!at(&d, "plant").as_table().unwrap().contains_key("mass"));
    assert_eq!(at(&d, "plant.length").as_float(), Some(2.0));
    assert_eq!(at(&d, "stages.1.optimizer.lr").as_float(), Some(0.5));
    assert!(
        !at(&d, "stages.1.optimizer")
            .as_table()
            .unwrap()
            .contains_key("steps")
    );
    assert_eq!(at(&d, "name").as_str(), Some("again"));
    let d = doc(&variant, &set(&["~stages.2.optimizer"]));
    assert!(!at(&d, "stages.1").as_table().unwrap().contains_key("optimizer"));
    let cases = [
        (
            "~plant.colour",
            "`plant` has no `colour`: there is nothing to delete",
        ),
        ("~optimizer.lr", "the config has no `optimizer`"),
        ("~stages.2", "an element of `stages` cannot be deleted"),
        ("~stages.3.trials", "there is no [[stages]] #3"),
        ("~seed.x", "`seed` holds an integer 1, not a table"),
        ("~plant..mass", "none of them empty"),
        ("~seed=1", "expected ~KEY (no value)"),
    ];
    for (arg, message) in cases {
        let e = err(&variant, &set(&[arg]));
        assert_eq!(e.file, PathBuf::from(format!("--set {arg}")), "{e}");
        assert!(e.message.contains(message), "{arg}: {e}");
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)]
struct Plant {
    #[serde(rename = "type")]
    kind: String,
    mass: f64,
    #[serde(default)]
    length: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)]
struct Stage {
    #[serde(rename = "type")]
    kind: String,
    trials: u32,
    #[serde(default)]
    optimizer: Option<Optimizer>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)]
struct Optimizer {
    lr: f64,
    steps: u32,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)]
struct Doc {
    seed: u64,
    name: String,
    plant: Plant,
    stages: Vec<Stage>,
}

#[test]
fn deserialisation_errors_name_the_file_or_set_key_that_wrote_the_value() {
    let dir = tempfile::tempdir().unwrap();
    let bad_base = BASE.replace("mass = 1.0", "mass = \"heavy\"");
    write(dir.path(), "sub/base.toml", &bad_base);
    let variant = write(dir.path(), "v.toml", "extends = \"sub/base.toml\"\nseed = 4\n");
    let e = compose(&variant, &Overrides::default())
        .unwrap()
        .deserialize::<Doc>()
        .unwrap_err();
    assert!(e.file.ends_with("sub/base.toml"), "{e}");
    assert_eq!(e.line, Some(6), "{e}");
    assert_eq!((e.table.as_str(), e.key.as_deref()), ("[plant]", Some("mass")));
    assert!(e.message.contains("invalid type: string \"heavy\""), "{e}");

    // Fixed by the variant: the error is gone and the variant's value is used.
    let fixed = write(
        dir.path(),
        "fixed.toml",
        "extends = \"sub/base.toml\"\nplant.mass = 2.0\n",
    );
    let d: Doc = compose(&fixed, &Overrides::default())
        .unwrap()
        .deserialize()
        .unwrap();
    assert_eq!(d.plant.mass, 2.0);

    let base = write(dir.path(), "base.toml", BASE);
    let stage_lr = compose(&base, &set(&["stages.2.optimizer.lr=0.5"])).unwrap();
    let d: Doc = stage_lr.deserialize().unwrap();
    assert_eq!(d.stages[1].optimizer.as_ref().unwrap().lr, 0.5);
    for (arg, key, message) in [
        ("stages.2.optimizer.lrr=0.5", "lrr", "unknown field `lrr`"),
        (
            "stages.2.optimizer.lr=fast",
            "lr",
            "invalid type: string \"fast\", expected f64",
        ),
        ("seed=-1", "seed", "expected u64"),
        ("plant.colour=1", "colour", "unknown field `colour`"),
    ] {
        let e = compose(&base, &set(&[arg]))
            .unwrap()
            .deserialize::<Doc>()
            .unwrap_err();
        let k = arg.split('=').next().unwrap();
        assert_eq!(e.file, PathBuf::from(format!("--set {k}")), "{arg}: {e}");
        assert_eq!(e.key.as_deref(), Some(key), "{arg}: {e}");
        assert!(e.message.contains(message), "{arg}: {e}");
        assert!(e.to_string().starts_with(&format!("--set {k}:")), "{e}");
    }
    // A plugin table reports errors of its sub-tables at its own header; the key is
    // still traced to the sub-table's value (here an unknown key given by --set).
    // (An internally tagged enum buffers its table as typetag does.)
    #[derive(Debug, Deserialize)]
    #[serde(tag = "type")]
    #[allow(dead_code)]
    enum Tagged {
        S1 { trials: u32 },
        S2 { trials: u32, optimizer: Optimizer },
    }
    #[derive(Debug, Deserialize)]
    #[allow(dead_code)]
    struct Checked {
        stages: Vec<Tagged>,
    }
    let ok: Checked = compose(&base, &set(&["seed=2"])).unwrap().deserialize().unwrap();
    assert!(matches!(ok.stages[1], Tagged::S2 { trials: 2, .. }));
    let e = compose(&base, &set(&["stages.2.optimizer.lrr=1"]))
        .unwrap()
        .deserialize::<Checked>()
        .unwrap_err();
    assert_eq!(e.file, PathBuf::from("--set stages.2.optimizer.lrr"), "{e}");
    let e = compose(
        &write(dir.path(), "lrr.toml", &format!("{BASE}lrr = 1\n")),
        &set(&["seed=1"]),
    )
    .unwrap()
    .deserialize::<Checked>()
    .unwrap_err();
    assert_eq!((e.line, e.key.as_deref()), (Some(19), Some("lrr")), "{e}");

    // A key of the base file, after an unrelated --set: still the base's line.
    let unknown = BASE.replace("length = 2.0", "lenght = 2.0");
    let typo = write(dir.path(), "typo.toml", &unknown);
    let e = compose(&typo, &set(&["seed=2"]))
        .unwrap()
        .deserialize::<Doc>()
        .unwrap_err();
    assert!(e.file.ends_with("typo.toml") && e.line == Some(7), "{e}");
    assert_eq!(e.key.as_deref(), Some("lenght"));
}

#[test]
fn path_keys_resolve_against_the_file_or_working_directory_that_wrote_them() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "robots/base.toml",
        "[plant]\ntype = \"TestPathPlant\"\nfile = \"robot.urdf\"\nother = \"robot.urdf\"\n",
    );
    let top = write(dir.path(), "exp/top.toml", "extends = \"../robots/base.toml\"\n");
    let d = doc(&top, &Overrides::default());
    // Joined as written (`..` is left to the file system, which knows symlinks).
    let want = std::path::absolute(dir.path().join("exp/../robots/robot.urdf")).unwrap();
    assert_eq!(at(&d, "plant.file").as_str(), want.to_str());
    // Only declared keys are paths.
    assert_eq!(at(&d, "plant.other").as_str(), Some("robot.urdf"));

    let from_cwd = doc(&top, &set(&["plant.file=here.urdf"]));
    let want = std::env::current_dir().unwrap().join("here.urdf");
    assert_eq!(at(&from_cwd, "plant.file").as_str(), want.to_str());
    let absolute = doc(&top, &set(&["plant.file=/abs/robot.urdf"]));
    assert_eq!(at(&absolute, "plant.file").as_str(), Some("/abs/robot.urdf"));

    // A --plant file's paths are relative to that file.
    let other = write(
        dir.path(),
        "elsewhere/p.toml",
        "[plant]\ntype = \"TestPathPlant\"\nfile = \"arm.urdf\"\n",
    );
    let swapped = Overrides {
        plant: Some(other),
        set: vec![],
    };
    let want = std::path::absolute(dir.path().join("elsewhere/arm.urdf")).unwrap();
    assert_eq!(at(&doc(&top, &swapped), "plant.file").as_str(), want.to_str());
}

#[test]
fn a_plain_file_is_deserialised_from_its_own_text() {
    let dir = tempfile::tempdir().unwrap();
    let base = write(
        dir.path(),
        "base.toml",
        &BASE.replace("seed = 1", "seed = \"one\""),
    );
    let composed = compose(&base, &Overrides::default()).unwrap();
    assert!(composed.plain.is_some());
    let e = composed.deserialize::<Doc>().unwrap_err();
    assert_eq!((e.line, e.key.as_deref()), (Some(1), Some("seed")), "{e}");
    let e = err(
        &write(dir.path(), "syntax.toml", "seed = 1\n[plant\n"),
        &Overrides::default(),
    );
    assert_eq!(e.line, Some(2), "{e}");
    let plantless = write(dir.path(), "plantless.toml", "seed = 1\n");
    let swap = Overrides {
        plant: Some(plantless),
        set: vec![],
    };
    let e = err(&base, &swap);
    assert!(e.file.ends_with("plantless.toml"), "{e}");
    assert!(e.message.contains("has no [plant] table"), "{e}");
}
