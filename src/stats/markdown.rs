//! `summary.md`: the aggregate as Markdown tables.

use std::fmt::Write as _;

use super::aggregate::Aggregate;
use super::percentile::Distribution;

/// The Markdown of an aggregate: one time-to-solve table over the methods, then per
/// method its seeds and a table per trial.
pub fn render(agg: &Aggregate) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Results over seeds\n");
    let _ = writeln!(
        md,
        "Cost: the reporting cost summed over a trial's time steps. Percentiles p5/p95: {}. \
         Time to solve: wall-clock seconds of the trials up to and including the first successful one.\n",
        agg.percentiles
    );
    let _ = writeln!(md, "## Time to solve\n");
    let _ = writeln!(
        md,
        "| method | runs | final trial succeeds | solved | median s | p5 s | p95 s | min s | max s | median first successful trial | median opt. steps per run |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for m in &agg.methods {
        let t = &m.time_to_solve;
        let s =
            |f: fn(&Distribution) -> f64| t.seconds.as_ref().map_or("–".into(), |d| format!("{:.1}", f(d)));
        let steps: Vec<f64> = m.runs.iter().map(|r| r.optimization_steps).collect();
        let final_ok = m.runs.iter().filter(|r| r.final_success).count();
        let _ = writeln!(
            md,
            "| {} | {} | {}/{} | {} | {} | {} | {} | {} | {} | {} | {} |",
            m.method,
            t.runs,
            final_ok,
            t.runs,
            t.solved,
            s(|d| d.median),
            s(|d| d.p5),
            s(|d| d.p95),
            s(|d| d.min),
            s(|d| d.max),
            t.trial.as_ref().map_or("–".into(), |d| format!("{}", d.median)),
            Distribution::of(&steps).map_or("–".into(), |d| format!("{:.0}", d.median)),
        );
    }
    per_seed(agg, &mut md);
    for m in &agg.methods {
        let _ = writeln!(md, "\n## {}\n", m.method);
        let seeds: Vec<String> = m.seeds.iter().map(u64::to_string).collect();
        let _ = writeln!(
            md,
            "{} complete run(s) of {} trial(s); seeds {}.",
            m.seeds.len(),
            m.trials_per_run,
            if seeds.is_empty() {
                "–".into()
            } else {
                seeds.join(", ")
            }
        );
        for r in &m.incomplete {
            let _ = writeln!(
                md,
                "Incomplete, left out: seed {} ({} of {} trials) in {}.",
                r.seed, r.trials_done, m.trials_per_run, r.dir
            );
        }
        if m.per_trial.is_empty() {
            continue;
        }
        let _ = writeln!(
            md,
            "\n| trial | stage | success rate | median cost | p5 cost | p95 cost | median opt. steps | p5–p95 opt. steps | median initial particle cost |"
        );
        let _ = writeln!(md, "|---:|---|---:|---:|---:|---:|---:|---:|---:|");
        for t in &m.per_trial {
            let steps = t.optimization_steps.as_ref();
            let _ = writeln!(
                md,
                "| {} | {} | {}/{} | {:.3} | {:.3} | {:.3} | {} | {} | {} |",
                t.trial,
                t.stage,
                t.successes,
                t.cost.n,
                t.cost.median,
                t.cost.p5,
                t.cost.p95,
                steps.map_or("–".into(), |d| format!("{:.0}", d.median)),
                steps.map_or("–".into(), |d| format!("{:.0}–{:.0}", d.p5, d.p95)),
                t.initial_particle_cost
                    .as_ref()
                    .map_or("–".into(), |d| format!("{:.2}", d.median)),
            );
        }
    }
    md
}

/// One row per seed, one column per method: each trial's cost (`*` = success) with
/// its optimisation steps in brackets; an unfinished run shows how far it got.
fn per_seed(agg: &Aggregate, md: &mut String) {
    let mut seeds: Vec<u64> = agg
        .methods
        .iter()
        .flat_map(|m| m.seeds.iter().chain(m.incomplete.iter().map(|r| &r.seed)))
        .copied()
        .collect();
    seeds.sort_unstable();
    seeds.dedup();
    if seeds.is_empty() {
        return;
    }
    let _ = writeln!(md, "\n## Per seed\n");
    let _ = writeln!(
        md,
        "Cost per trial (`*` = success; optimisation steps in brackets).\n"
    );
    let names: Vec<&str> = agg.methods.iter().map(|m| m.method.as_str()).collect();
    let _ = writeln!(md, "| seed | {} |", names.join(" | "));
    let _ = writeln!(md, "|---:|{}", "---|".repeat(names.len()));
    for seed in seeds {
        let cells: Vec<String> = agg.methods.iter().map(|m| seed_cell(m, seed)).collect();
        let _ = writeln!(md, "| {seed} | {} |", cells.join(" | "));
    }
}

fn seed_cell(m: &super::aggregate::MethodSummary, seed: u64) -> String {
    if let Some(run) = m.runs.iter().find(|r| r.seed == seed) {
        let trials: Vec<String> = run
            .trials
            .iter()
            .map(|t| {
                let mark = if t.success { "\\*" } else { "" };
                match t.optimization_steps {
                    Some(steps) => format!("{:.1}{mark} ({steps:.0})", t.cost),
                    None => format!("{:.1}{mark}", t.cost),
                }
            })
            .collect();
        return trials.join(", ");
    }
    match m.incomplete.iter().find(|r| r.seed == seed) {
        Some(r) => format!("incomplete ({} of {} trials)", r.trials_done, m.trials_per_run),
        None => "–".into(),
    }
}
