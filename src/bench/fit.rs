//! `ebpilco bench fit`: the GP hyperparameter fit with each L-BFGS line search, side
//! by side on the same data: the log marginal likelihood reached and the time taken.

use ebpilco_api::optim::LineSearch;
use ebpilco_api::{DynamicsModel, Error, FitReport};
use serde::Serialize;

use super::{synthetic_cartpole, time_repeats};

/// One row of `ebpilco bench fit`: both GPs of the cart-pole speed-integration model
/// fitted with one line search.
#[derive(Debug, Clone, Serialize)]
pub struct FitBenchRow {
    /// Training points.
    pub n: usize,
    /// Degree of the polynomial kernel part (0: SE only).
    pub polynomial_degree: usize,
    /// Whether the signal std was fitted too.
    pub train_signal: bool,
    /// `armijo` or `strong_wolfe`.
    pub line_search: LineSearch,
    /// Log marginal likelihood reached, summed over the GPs.
    pub log_marginal_likelihood: f64,
    /// L-BFGS iterations, summed over the GPs.
    pub iterations: usize,
    /// Median seconds of the fit (both GPs).
    pub fit_s: f64,
}

/// Runs `ebpilco bench fit` and prints its table, then one JSON line per row.
pub fn fit_report(ns: &[usize], degrees: &[usize], repeats: usize) -> Result<Vec<FitBenchRow>, Error> {
    println!(
        "GP fit of the cart-pole speed-integration model (2 GPs, 6 features) on synthetic cart-pole data, \
         L-BFGS with each line search, 1 thread, {repeats} repeats, medians"
    );
    println!(
        "{:>5} {:>2} {:>6} {:>13} {:>14} {:>6} {:>9}",
        "N", "P", "λ fit", "line search", "log ML", "iters", "fit s"
    );
    let mut rows = Vec::new();
    for &n in ns {
        let (spec, data) = synthetic_cartpole(n)?;
        for &degree in degrees {
            for train_signal in [false, true] {
                for line_search in [LineSearch::Armijo, LineSearch::StrongWolfe] {
                    let config = ebpilco_gp::GpConfig {
                        polynomial_degree: degree,
                        train_signal,
                        optimizer: ebpilco_gp::fit::FitMethod::Lbfgs {
                            max_iterations: 200,
                            value_tolerance: 1e-9,
                            line_search,
                        },
                        ..Default::default()
                    };
                    config.check()?;
                    let fit = || -> Result<FitReport, Error> {
                        let mut m = ebpilco_gp::SpeedIntegrationGp::new(config.clone())?;
                        m.fit(&spec, &data, &mut ebpilco_api::observer::Silent)
                    };
                    let report = fit()?;
                    let timing = time_repeats(repeats, || {
                        fit().expect("the same fit succeeded above");
                    });
                    let row = FitBenchRow {
                        n,
                        polynomial_degree: degree,
                        train_signal,
                        line_search,
                        log_marginal_likelihood: report
                            .outputs
                            .iter()
                            .map(|o| o.log_marginal_likelihood)
                            .sum(),
                        iterations: report.outputs.iter().map(|o| o.iterations).sum(),
                        fit_s: timing.median_s,
                    };
                    println!(
                        "{:>5} {:>2} {:>6} {:>13} {:>14.4} {:>6} {:>9.4}",
                        n,
                        degree,
                        train_signal,
                        format!("{line_search:?}"),
                        row.log_marginal_likelihood,
                        row.iterations,
                        row.fit_s
                    );
                    rows.push(row);
                }
            }
        }
    }
    for row in &rows {
        println!("{}", serde_json::to_string(row).expect("plain numbers"));
    }
    Ok(rows)
}
