//! `cost_per_trial.png`: median cost per trial with the 5–95 percentile band, and
//! the success rate per trial in a second panel.

use std::path::{Path, PathBuf};

use anyhow::Result;
use plotters::prelude::*;

use super::draw::{colour, err, padded, write_png};
use crate::stats::aggregate::Aggregate;

/// Plots every method of `agg` into `path`; returns `path`.
pub fn plot(agg: &Aggregate, path: &Path) -> Result<PathBuf> {
    let trials = agg
        .methods
        .iter()
        .map(|m| m.per_trial.len())
        .max()
        .unwrap_or(0)
        .max(1);
    let (lo, hi) = agg
        .methods
        .iter()
        .flat_map(|m| &m.per_trial)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t.cost.p5), hi.max(t.cost.p95))
        });
    let (lo, hi) = padded(lo, hi);
    let x_range = -0.3..(trials as f64 - 0.7);
    write_png(path, |tmp| {
        let root = BitMapBackend::new(tmp, (1000, 760)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (upper, lower) = root.split_vertically(480);
        let mut chart = ChartBuilder::on(&upper)
            .caption(
                "Cost per trial: median and 5–95 percentile band over seeds",
                ("sans-serif", 22),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(x_range.clone(), lo..hi)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_labels(trials.min(20))
            .x_label_formatter(&|x| format!("{x:.0}"))
            .x_desc("trial")
            .y_desc("cost (summed over the trial)")
            .draw()
            .map_err(err)?;
        for (i, m) in agg.methods.iter().enumerate() {
            let c = colour(i);
            let mut band: Vec<(f64, f64)> =
                m.per_trial.iter().map(|t| (t.trial as f64, t.cost.p95)).collect();
            band.extend(m.per_trial.iter().rev().map(|t| (t.trial as f64, t.cost.p5)));
            chart
                .draw_series(std::iter::once(Polygon::new(band, c.mix(0.18).filled())))
                .map_err(err)?;
            let median: Vec<(f64, f64)> = m
                .per_trial
                .iter()
                .map(|t| (t.trial as f64, t.cost.median))
                .collect();
            chart
                .draw_series(LineSeries::new(median.clone(), c.stroke_width(2)))
                .map_err(err)?
                .label(format!("{} ({} seeds)", m.method, m.seeds.len()))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
            chart
                .draw_series(median.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(err)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(err)?;

        let mut rate = ChartBuilder::on(&lower)
            .caption("Success rate per trial", ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(x_range.clone(), -0.05..1.05)
            .map_err(err)?;
        rate.configure_mesh()
            .x_labels(trials.min(20))
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_labels(6)
            .x_desc("trial")
            .y_desc("success rate")
            .draw()
            .map_err(err)?;
        for (i, m) in agg.methods.iter().enumerate() {
            let c = colour(i);
            let points: Vec<(f64, f64)> = m
                .per_trial
                .iter()
                .map(|t| (t.trial as f64, t.success_rate))
                .collect();
            rate.draw_series(LineSeries::new(points.clone(), c.stroke_width(2)))
                .map_err(err)?;
            rate.draw_series(points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(err)?;
        }
        root.present().map_err(err)?;
        Ok(())
    })?;
    Ok(path.to_path_buf())
}
