//! `ebpilco bench step` as a user runs it: the synthetic cart-pole case (one row per
//! kernel degree and SoD mode) and a config's own MC-PILCO step, with the errors for
//! arguments that do not apply. Timings are not asserted: the rows' shapes are.

mod common;

use common::{ebpilco, stderr, stdout};

/// The JSON lines after the table.
fn rows(out: &str) -> Vec<serde_json::Value> {
    out.lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn the_synthetic_case_has_a_row_per_degree_and_mode() {
    let out = stdout(&ebpilco(&[
        "bench",
        "step",
        "--n",
        "30",
        "--threads",
        "1",
        "--repeats",
        "1",
        "--polynomial-degree",
        "0,2",
    ]));
    let rows = rows(&out);
    let cases: Vec<(u64, bool)> = rows
        .iter()
        .map(|r| {
            (
                r["polynomial_degree"].as_u64().unwrap(),
                r["sod"].as_bool().unwrap(),
            )
        })
        .collect();
    assert_eq!(cases, [(0, false), (0, true), (2, false), (2, true)], "{out}");
    for r in &rows {
        assert_eq!(r["n"], 30);
        assert_eq!(r["kept"].as_array().unwrap().len(), 2, "two velocity GPs: {r}");
        assert!(r["step_s"].as_f64().unwrap() > 0.0 && r["gemm_s"].as_f64().unwrap() > 0.0);
    }
    assert_eq!(
        rows[0]["kept"],
        serde_json::json!([30, 30]),
        "the exact GP keeps every point"
    );
}

/// `bench step` of the pendubot's EB config on 40 points with 8 particles, one
/// repeat, without `[model]`'s subset of data, plus `extra` arguments.
fn bench_pendubot_step(extra: &[&str]) -> String {
    let mut args = vec![
        "bench",
        "step",
        "models/pendubot/eb-mc-pilco.toml",
        "--n",
        "40",
        "--threads",
        "1",
        "--repeats",
        "1",
        "--set",
        "stages.4.optimizer.particles=8",
        "--set",
        "~model.sod",
    ];
    args.extend_from_slice(extra);
    stdout(&ebpilco(&args))
}

#[test]
fn a_config_times_its_own_mcpilco_stage() {
    let out = bench_pendubot_step(&[]);
    // The horizon (90 steps) plus the stage's 1 s particle margin (20), 8 particles.
    assert!(out.contains("([[stages]] #4): 8 particles × 110 steps"), "{out}");
    let rows = rows(&out);
    assert_eq!(rows.len(), 1, "{out}");
    assert_eq!(rows[0]["kept"], serde_json::json!([40, 40]), "{out}");
    assert_eq!(rows[0]["sod"], false);
    assert!(rows[0].get("polynomial_degree").is_none());

    // A stage with a model of its own is timed with that model: here the same GP with a
    // subset of data whose threshold (a latent std of 1000) keeps only the first point.
    let out = bench_pendubot_step(&[
        "--set",
        "stages.4.model.type=SpeedIntegrationGp",
        "--set",
        "stages.4.model.sod.threshold=1000.0",
        "--set",
        "stages.4.model.sod.mode=absolute",
    ]);
    let own = crate::rows(&out);
    assert_eq!(own[0]["sod"], true, "{out}");
    let kept: Vec<u64> = serde_json::from_value(own[0]["kept"].clone()).unwrap();
    assert!(kept.iter().all(|&k| k < 40), "{out}");

    for (args, message) in [
        (
            vec!["models/pendubot/base.toml"],
            "models/pendubot/base.toml: has no McPilcoTrials stage",
        ),
        (
            vec!["models/pendubot/eb-mc-pilco.toml", "--polynomial-degree", "2"],
            "with a CONFIG its [model] table says",
        ),
        (vec!["--set", "seed=2"], "give one to time its step"),
        (
            vec!["--polynomial-degree", "3"],
            "--polynomial-degree must be 0, 1 or 2, got 3",
        ),
    ] {
        let mut all = vec!["bench", "step", "--n", "30", "--repeats", "1"];
        all.extend(args.iter().copied());
        let err = stderr(&ebpilco(&all));
        assert!(err.contains(message), "{args:?}: {err}");
    }
}

#[test]
fn simd_levels_are_timed_side_by_side_and_checked_against_the_cpu() {
    let out = stdout(&ebpilco(&[
        "bench",
        "step",
        "--n",
        "20",
        "--threads",
        "1",
        "--repeats",
        "1",
        "--sod",
        "--simd",
        "scalar,scalar",
    ]));
    assert!(
        out.contains("CPU: ") && out.contains("widest SIMD"),
        "the hardware line: {out}"
    );
    let levels: Vec<String> = rows(&out)
        .iter()
        .map(|r| r["simd"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(levels, ["scalar", "scalar"], "{out}");
    let gp = stdout(&ebpilco(&[
        "bench",
        "gp",
        "--n",
        "20",
        "--repeats",
        "1",
        "--simd",
        "scalar",
    ]));
    assert_eq!(rows(&gp)[0]["simd"], "scalar", "{gp}");

    let err = stderr(&ebpilco(&["bench", "step", "--n", "20", "--simd", "avx9"]));
    assert!(
        err.contains("expected scalar, avx2 or avx512, got `avx9`"),
        "{err}"
    );
    if ebpilco_api::simd::detected() < ebpilco_api::simd::SimdLevel::Avx512 {
        let err = stderr(&ebpilco(&["bench", "gp", "--n", "20", "--simd", "avx512"]));
        assert!(err.contains("this CPU supports at most"), "{err}");
    }
}

#[test]
fn the_policy_bench_has_a_row_per_basis_count_and_level() {
    let out = stdout(&ebpilco(&[
        "bench",
        "policy",
        "--basis",
        "8,21",
        "--particles",
        "37",
        "--steps",
        "3",
        "--repeats",
        "1",
        "--simd",
        "scalar",
    ]));
    let rows = rows(&out);
    let cases: Vec<(u64, &str)> = rows
        .iter()
        .map(|r| (r["basis"].as_u64().unwrap(), r["simd"].as_str().unwrap()))
        .collect();
    assert_eq!(cases, [(8, "scalar"), (21, "scalar")], "{out}");
    for r in &rows {
        assert_eq!(
            (r["particles"].as_u64(), r["steps"].as_u64()),
            (Some(37), Some(3))
        );
        for key in [
            "forward_s",
            "forward_dropout_s",
            "backward_s",
            "forward_ns_per_tile",
        ] {
            assert!(r[key].as_f64().unwrap() > 0.0, "{key}: {r}");
        }
    }
    let err = stderr(&ebpilco(&["bench", "policy", "--particles", "0"]));
    assert!(err.contains("must be positive"), "{err}");
}

#[test]
fn the_pretrain_bench_has_a_row_per_size_and_level() {
    let out = stdout(&ebpilco(&[
        "bench",
        "pretrain",
        "--points",
        "40,61",
        "--basis",
        "9",
        "--repeats",
        "1",
        "--simd",
        "scalar",
    ]));
    let rows = rows(&out);
    let cases: Vec<(u64, u64, &str)> = rows
        .iter()
        .map(|r| {
            (
                r["points"].as_u64().unwrap(),
                r["basis"].as_u64().unwrap(),
                r["simd"].as_str().unwrap(),
            )
        })
        .collect();
    assert_eq!(cases, [(40, 9, "scalar"), (61, 9, "scalar")], "{out}");
    for r in &rows {
        for key in [
            "evaluation_s",
            "gram_s",
            "gram_nalgebra_s",
            "inverse_s",
            "inverse_nalgebra_s",
        ] {
            assert!(r[key].as_f64().unwrap() > 0.0, "{key}: {r}");
        }
    }
    let err = stderr(&ebpilco(&["bench", "pretrain", "--basis", "0"]));
    assert!(err.contains("must be positive"), "{err}");
}
