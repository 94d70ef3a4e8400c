//! Property tests of the front door: every loader of user-supplied files (experiment
//! and plant configs, URDFs, CSV tables, fitted-model files, policy files) is fed
//! mutated copies of valid files and arbitrary bytes, and must answer each with a
//! value or an error — never a panic — in bounded time. What a loader accepts must
//! also be usable: a loaded plant steps, a loaded model predicts, a loaded policy
//! acts, each again without a panic.
//!
//! Cases per loader: `EBPILCO_FUZZ_CASES` (default 2 000, so the test suite stays
//! short). The documented full run, 10⁵ inputs in all over the five loaders:
//!
//! ```text
//! EBPILCO_FUZZ_CASES=20000 cargo test --release --test fuzz_loaders
//! ```
//!
//! A failure prints the smallest input proptest could shrink it to and saves its
//! seed under `tests/fuzz_loaders.proptest-regressions`, which then replays first.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use ebpilco::api::model::predict_one;
use ebpilco::api::observer::Silent;
use ebpilco::api::{DynamicsModel, Plant, Policy, SystemSpec};
use ebpilco::rapier::{UrdfPlant, UrdfPlantConfig};
use ebpilco::table::Table;
use ebpilco::{ExperimentConfig, PlantTable, model_io, synthetic};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};

/// Tokens a mutation inserts: numbers at the edges of what a setting accepts,
/// delimiters of the formats, and names the files use.
const TOKENS: &[&str] = &[
    "0",
    "-1",
    "1",
    "2",
    "1e12",
    "1e308",
    "-1e308",
    "1e-320",
    "nan",
    "inf",
    "-inf",
    "NaN",
    "0.0",
    "-0.0",
    "3",
    "100000",
    "18446744073709551615",
    "[",
    "]",
    "{",
    "}",
    "\"",
    "'",
    "=",
    ",",
    ".",
    ":",
    "\n",
    " ",
    "#",
    "<",
    ">",
    "/>",
    "</",
    "[[stages]]",
    "[plant]",
    "null",
    "true",
    "false",
    "type",
    "\"type\"",
    "[]",
    "{}",
    "\u{feff}",
    "\u{0}",
    "é",
    "trials",
    "horizon",
    "particles",
    "-",
    "e",
    "x0_var",
    "window",
];

/// One edit of a file's bytes at a position (taken modulo the length).
#[derive(Debug, Clone)]
enum Mutation {
    Delete {
        at: usize,
        len: usize,
    },
    Insert {
        at: usize,
        token: usize,
    },
    Replace {
        at: usize,
        len: usize,
        token: usize,
    },
    /// Replaces the next number at or after `at` by a token.
    Number {
        at: usize,
        token: usize,
    },
    DuplicateLine {
        at: usize,
    },
    Byte {
        at: usize,
        value: u8,
    },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let t = 0..TOKENS.len();
    prop_oneof![
        (any::<usize>(), 1usize..40).prop_map(|(at, len)| Mutation::Delete { at, len }),
        (any::<usize>(), t.clone()).prop_map(|(at, token)| Mutation::Insert { at, token }),
        (any::<usize>(), 1usize..12, t.clone()).prop_map(|(at, len, token)| Mutation::Replace {
            at,
            len,
            token
        }),
        (any::<usize>(), t.clone()).prop_map(|(at, token)| Mutation::Number { at, token }),
        (any::<usize>(), t).prop_map(|(at, token)| Mutation::Number { at, token }),
        any::<usize>().prop_map(|at| Mutation::DuplicateLine { at }),
        (any::<usize>(), any::<u8>()).prop_map(|(at, value)| Mutation::Byte { at, value }),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    let n = bytes.len().max(1);
    let clamp = |at: usize, len: usize, bytes: &Vec<u8>| {
        let start = at % n;
        let start = start.min(bytes.len());
        (start, (start + len).min(bytes.len()))
    };
    match *m {
        Mutation::Delete { at, len } => {
            let (a, b) = clamp(at, len, bytes);
            bytes.drain(a..b);
        }
        Mutation::Insert { at, token } => {
            let (a, _) = clamp(at, 0, bytes);
            bytes.splice(a..a, TOKENS[token].bytes());
        }
        Mutation::Replace { at, len, token } => {
            let (a, b) = clamp(at, len, bytes);
            bytes.splice(a..b, TOKENS[token].bytes());
        }
        Mutation::Number { at, token } => {
            let (a, _) = clamp(at, 0, bytes);
            let Some(start) = bytes[a..].iter().position(u8::is_ascii_digit).map(|p| p + a) else {
                return;
            };
            let numeric = |c: &u8| c.is_ascii_digit() || matches!(c, b'.' | b'e' | b'E' | b'-' | b'+');
            let end = bytes[start..]
                .iter()
                .position(|c| !numeric(c))
                .map_or(bytes.len(), |p| p + start);
            bytes.splice(start..end, TOKENS[token].bytes());
        }
        Mutation::DuplicateLine { at } => {
            let (a, _) = clamp(at, 0, bytes);
            let start = bytes[..a].iter().rposition(|&c| c == b'\n').map_or(0, |p| p + 1);
            let end = bytes[a..]
                .iter()
                .position(|&c| c == b'\n')
                .map_or(bytes.len(), |p| p + a + 1);
            let line = bytes[start..end].to_vec();
            bytes.splice(end..end, line);
        }
        Mutation::Byte { at, value } => {
            if !bytes.is_empty() {
                let i = at % bytes.len();
                bytes[i] = value;
            }
        }
    }
}

/// An input: a mutated copy of one of the valid files, or (one case in eight)
/// arbitrary bytes.
fn input(valid: usize) -> impl Strategy<Value = (usize, Vec<Mutation>, Option<Vec<u8>>)> {
    (
        0..valid,
        prop::collection::vec(mutation(), 0..6),
        prop_oneof![7 => Just(None), 1 => prop::collection::vec(any::<u8>(), 0..300).prop_map(Some)],
    )
}

fn mutated(valid: &[String], case: &(usize, Vec<Mutation>, Option<Vec<u8>>)) -> String {
    let (which, mutations, raw) = case;
    let mut bytes = match raw {
        Some(raw) => raw.clone(),
        None => valid[*which].clone().into_bytes(),
    };
    for m in mutations {
        apply(&mut bytes, m);
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

fn cases() -> u32 {
    match std::env::var("EBPILCO_FUZZ_CASES") {
        Ok(v) => v.parse().expect("EBPILCO_FUZZ_CASES is a number of cases"),
        Err(_) => 2_000,
    }
}

/// Longest a single input may take: no loader does work that grows with a number
/// inside the file before checking it.
const SLOWEST: Duration = Duration::from_secs(5);

/// Runs `check` on `cases()` inputs built from `valid`; a panic fails the case (and
/// proptest shrinks it), as does an input that takes longer than [`SLOWEST`].
fn fuzz(name: &str, valid: Vec<String>, check: impl FnMut(usize, &str) -> bool) {
    // proptest's runner takes a `Fn`; the check and the record keep state between cases.
    let check = std::cell::RefCell::new(check);
    let slowest = std::cell::Cell::new(Duration::ZERO);
    let accepted = std::cell::Cell::new(0usize);
    let mut runner = TestRunner::new(Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    });
    let result = runner.run(&input(valid.len()), |case| {
        let text = mutated(&valid, &case);
        let start = Instant::now();
        if (check.borrow_mut())(case.0, &text) {
            accepted.set(accepted.get() + 1);
        }
        let took = start.elapsed();
        slowest.set(slowest.get().max(took));
        if took > SLOWEST {
            return Err(TestCaseError::fail(format!("{name}: one input took {took:?}")));
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
    eprintln!(
        "{name}: {} inputs, {} accepted and used, slowest {:?}",
        cases(),
        accepted.get(),
        slowest.get()
    );
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap()
}

/// The shipped configs, as (folder inside `models/`, text).
fn shipped_configs() -> Vec<(PathBuf, String)> {
    let mut out = Vec::new();
    for dir in [
        "cartpole",
        "cartpole/variants",
        "pendubot",
        "pendubot/variants",
        "double_cartpole",
    ] {
        for entry in std::fs::read_dir(root().join("models").join(dir)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                out.push((PathBuf::from(dir), read(&path)));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn config_loader_never_panics() {
    // A copy of `models/`, so that a mutated config sits beside the files it names
    // (`extends`, `urdf`) and nothing in the repository is written.
    let tmp = tempfile::tempdir().unwrap();
    copy_dir(&root().join("models"), &tmp.path().join("models"));
    let configs = shipped_configs();
    let folders: Vec<PathBuf> = configs
        .iter()
        .map(|(d, _)| tmp.path().join("models").join(d))
        .collect();
    let texts: Vec<String> = configs.into_iter().map(|(_, t)| t).collect();
    // Each input sits in the folder of the valid file it was made from.
    fuzz("config", texts, |which, text| {
        let path = folders[which].join("fuzz-case.toml");
        std::fs::write(&path, text).unwrap();
        let experiment = ExperimentConfig::load(&path).map(|c| c.to_toml()).is_ok();
        let plant = PlantTable::load(&path)
            .map(|mut p| step_a_little(p.as_mut()))
            .is_ok();
        experiment || plant
    });
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let (src, dst) = (entry.path(), to.join(entry.file_name()));
        if src.is_dir() {
            if entry.file_name() != "results" {
                copy_dir(&src, &dst);
            }
        } else {
            std::fs::copy(&src, &dst).unwrap();
        }
    }
}

/// Resets to rest and steps a few times at the input bounds: must not panic (an
/// error, say for a state that leaves the finite numbers, is an answer).
fn step_a_little(plant: &mut dyn Plant) {
    let spec = plant.spec();
    if plant.reset(&plant.rest_state()).is_err() {
        return;
    }
    let u: Vec<f64> = spec.input_bounds.iter().map(|b| b.upper).collect();
    for _ in 0..3 {
        if plant.step(&u).is_err() {
            return;
        }
    }
}

#[test]
fn urdf_loader_never_panics() {
    let urdfs: Vec<String> = [
        "models/pendubot/pendubot.urdf",
        "models/pendubot/variants/heavy-upper.urdf",
        "models/cartpole/cartpole.urdf",
        "models/double_cartpole/double_cartpole.urdf",
    ]
    .iter()
    .map(|p| read(&root().join(p)))
    .collect();
    let configs = [UrdfPlantConfig::new("fuzz.urdf"), pendubot_config()];
    let mut i = 0usize;
    fuzz("urdf", urdfs, |_, text| {
        i += 1;
        UrdfPlant::from_urdf_str(text, "fuzz.urdf", configs[i % 2].clone())
            .map(|mut plant| step_a_little(&mut plant))
            .is_ok()
    });
}

fn pendubot_config() -> UrdfPlantConfig {
    let mut c = UrdfPlantConfig::new("fuzz.urdf");
    c.joints = Some(vec!["shoulder".into(), "elbow".into()]);
    c.actuated = Some(vec!["shoulder".into()]);
    c
}

/// A cart-pole spec and random-input transitions on it.
fn cartpole_data() -> (SystemSpec, ebpilco::api::Transitions) {
    let mut plant = PlantTable::load(&root().join("models/cartpole/simulate.toml")).unwrap();
    let data = synthetic::random_rollouts(plant.as_mut(), 2, 15, 0.01, 0.01, 1).unwrap();
    (plant.spec(), data)
}

#[test]
fn csv_reader_never_panics() {
    let (spec, data) = cartpole_data();
    let transitions = model_io::transitions_table(&spec, &data).to_csv();
    let inputs = read(&root().join("models/cartpole/inputs-sine.csv"));
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("fuzz.csv");
    let header = model_io::transitions_header(&spec);
    fuzz("csv", vec![transitions, inputs], |_, text| {
        let table = Table::parse(text, &path).is_ok();
        let _ = Table::parse_expecting(text, &path, Some(&header));
        std::fs::write(&path, text).unwrap();
        model_io::read_transitions(&path, &spec).is_ok() || table
    });
}

#[test]
fn model_file_loader_never_panics() {
    let (spec, data) = cartpole_data();
    let mut valid = Vec::new();
    for config in [
        r#"{"type":"SpeedIntegrationGp"}"#,
        r#"{"type":"FullStateGp"}"#,
        r#"{"type":"SpeedIntegrationGp","sod":{"threshold":0.5},"polynomial_degree":1}"#,
    ] {
        let mut model: Box<dyn DynamicsModel> = serde_json::from_str(config).unwrap();
        model.fit(&spec, &data, &mut Silent).unwrap();
        valid.push(serde_json::to_string_pretty(&model).unwrap());
    }
    let (x, u) = (data.states[3].clone(), data.inputs[3].clone());
    fuzz("model", valid, |_, text| {
        let Ok(model) = serde_json::from_str::<Box<dyn DynamicsModel>>(text) else {
            return false;
        };
        let _ = predict_one(model.as_ref(), &x, &u);
        let _ = model.linearize(&x, &u);
        true
    });
}

#[test]
fn policy_file_loader_never_panics() {
    let (spec, _) = cartpole_data();
    let mut rbf: Box<dyn Policy> = serde_json::from_str(r#"{"type":"RbfPolicy","basis":5}"#).unwrap();
    use rand::SeedableRng;
    rbf.initialize(&spec, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let tvl = r#"{"type":"TimeVaryingLinear","states":[[0,0,0,0],[0.1,0,0.2,0]],"raw_inputs":[[1.0],[2.0]],
        "gains":[[0.5,0.1,-3,0.2],[0.4,0.1,-2,0.1]],"bounds":[{"lower":-10,"upper":10}],"squash":true}"#;
    let valid = vec![serde_json::to_string_pretty(&rbf).unwrap(), tvl.to_string()];
    fuzz("policy", valid, |_, text| {
        let Ok(policy) = serde_json::from_str::<Box<dyn Policy>>(text) else {
            return false;
        };
        let mut u = vec![0.0; spec.input_dim()];
        for t in 0..3 {
            let _ = policy.act(&[0.1, 0.0, 0.2, 0.0], t, &mut u);
        }
        true
    });
}
