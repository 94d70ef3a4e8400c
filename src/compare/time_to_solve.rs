//! `time_to_solve.png`: per method a strip of the solved runs' times to solve, with
//! the median (bar) and the 5–95 percentile range (whisker); the label counts the
//! solved runs, so unsolved ones are visible as the difference. The time axis is
//! logarithmic: a GP-iLQR solve takes seconds, an MC-PILCO one many minutes.

use std::path::{Path, PathBuf};

use anyhow::Result;
use plotters::prelude::*;

use super::draw::{colour, err, write_png};
use crate::stats::aggregate::Aggregate;

/// Plots every method of `agg` into `path`; returns `path`.
pub fn plot(agg: &Aggregate, path: &Path) -> Result<PathBuf> {
    let k = agg.methods.len().max(1);
    let times = || {
        agg.methods
            .iter()
            .flat_map(|m| m.runs.iter().filter_map(|r| r.seconds_to_solve))
            .filter(|s| *s > 0.0)
    };
    let hi = times().fold(0.0_f64, f64::max);
    let lo = times().fold(f64::INFINITY, f64::min);
    // Half a decade of margin on both sides; 1–10 s when nothing was solved.
    let (lo, hi) = if hi > 0.0 {
        ((lo / 3.0).max(1e-3), hi * 3.0)
    } else {
        (1.0, 10.0)
    };
    let labels: Vec<String> = agg
        .methods
        .iter()
        .map(|m| {
            format!(
                "{} ({}/{} solved)",
                m.method, m.time_to_solve.solved, m.time_to_solve.runs
            )
        })
        .collect();
    write_png(path, |tmp| {
        let root = BitMapBackend::new(tmp, (260 + 220 * k as u32, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let label = |x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Time to solve (runs that never succeeded are not drawn)",
                ("sans-serif", 20),
            )
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5..(k as f64 - 0.5), (lo..hi).log_scale())
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            // k ticks over a range of width k land on the integers: one per method.
            .x_labels(k)
            .x_label_formatter(&label)
            .x_label_style(("sans-serif", 15))
            .y_desc("wall-clock seconds up to the first successful trial (log scale)")
            .draw()
            .map_err(err)?;
        for (i, m) in agg.methods.iter().enumerate() {
            let c = colour(i);
            let x = i as f64;
            let solved: Vec<f64> = m.runs.iter().filter_map(|r| r.seconds_to_solve).collect();
            let n = solved.len().max(1) as f64;
            // Spread the points sideways by rank so that equal times stay visible.
            chart
                .draw_series(solved.iter().enumerate().map(|(j, &s)| {
                    let dx = 0.25 * ((j as f64 + 0.5) / n - 0.5);
                    Circle::new((x + dx, s), 4, c.stroke_width(2))
                }))
                .map_err(err)?;
            if let Some(d) = &m.time_to_solve.seconds {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x, d.p5), (x, d.p95)],
                        c.stroke_width(1),
                    )))
                    .map_err(err)?;
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x - 0.2, d.median), (x + 0.2, d.median)],
                        c.stroke_width(3),
                    )))
                    .map_err(err)?;
            }
        }
        root.present().map_err(err)?;
        Ok(())
    })?;
    Ok(path.to_path_buf())
}
