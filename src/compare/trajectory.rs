//! `trajectory_<method>_seed<N>.png`: a run's final trial on the plant (the cart
//! position, the pole angle and the input over time, from `trajectory.csv`)
//! against the model's particle prediction (mean and 5–95 percentile band).

use std::path::Path;

use anyhow::{Context, Result, bail};
use ebpilco_api::{DynamicsModel, Policy};
use plotters::prelude::*;

use super::draw::{colour, err, padded, write_png};
use crate::ExperimentConfig;
use crate::prediction::{ParticleStart, Particles, predict_particles};
use crate::stats::discover::{RunRecord, load_trial_json};
use crate::stats::percentile::percentile;
use crate::table::Table;

/// One panel: the plant's values, and the prediction's mean and band.
struct Panel {
    name: String,
    plant: Vec<(f64, f64)>,
    mean: Vec<(f64, f64)>,
    band: Vec<(f64, f64, f64)>,
}

fn panel(name: &str, times: &[f64], plant: Vec<f64>, particles: &Particles, i: usize, input: bool) -> Panel {
    let steps = if input {
        // The plant applies no input at its last state.
        particles.inputs.len().saturating_sub(1)
    } else {
        particles.states.len()
    };
    let (mut mean, mut band) = (Vec::new(), Vec::new());
    for t in 0..steps.min(times.len()) {
        let col = particles.column(t, i, input);
        let m = col.iter().sum::<f64>() / col.len() as f64;
        mean.push((times[t], m));
        band.push((
            times[t],
            percentile(&col, 5.0).unwrap_or(m),
            percentile(&col, 95.0).unwrap_or(m),
        ));
    }
    Panel {
        name: name.to_string(),
        plant: times
            .iter()
            .zip(plant)
            .filter(|(_, v)| v.is_finite())
            .map(|(&t, v)| (t, v))
            .collect(),
        mean,
        band,
    }
}

/// Plots the final trial of `run` (colour of method `m`) into `file`.
pub fn plot(run: &RunRecord, m: usize, particles: usize, seed: u64, file: &Path) -> Result<()> {
    if !run.is_complete() {
        bail!(
            "the run is incomplete ({} of {} trials)",
            run.trials.len(),
            run.expected_trials
        );
    }
    let Some(last) = run.expected_trials.checked_sub(1) else {
        bail!("the run's config has no trials");
    };
    let trial = run.dir.join(format!("trial_{last:03}"));
    let (model_file, policy_file) = (trial.join("model.json"), trial.join("policy.json"));
    for f in [&model_file, &policy_file] {
        if !f.is_file() {
            bail!("the final trial has no {}", f.display());
        }
    }
    let cfg = ExperimentConfig::load(&run.dir.join("config.toml"))?;
    let spec = cfg.plant.spec();
    let model: Box<dyn DynamicsModel> = load_trial_json(&model_file)?;
    let policy: Box<dyn Policy> = load_trial_json(&policy_file)?;
    let Table { header, rows } = Table::read_with_blanks(&trial.join("trajectory.csv"))?;
    let col = |name: &str| -> Result<Vec<f64>> {
        let j = header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no column {name}", trial.join("trajectory.csv").display()))?;
        Ok(rows.iter().map(|r| r[j]).collect())
    };
    let times = col("t")?;
    let x0 = cfg.rollout.mean(&cfg.plant.rest_state());
    let x0_std = cfg.rollout.x0_var.stds(x0.len())?;
    let start = ParticleStart {
        particles,
        x0_mean: &x0,
        x0_std: &x0_std,
    };
    let pred = predict_particles(model.as_ref(), policy.as_ref(), start, rows.len(), seed)
        .with_context(|| format!("predicting with {}", model_file.display()))?;
    // One panel per generalised position (the joint coordinates), then one per input.
    let positions: Vec<usize> = if spec.position_velocity.is_empty() {
        (0..spec.state_dim()).collect()
    } else {
        spec.position_velocity.iter().map(|pv| pv.position).collect()
    };
    let mut panels = Vec::new();
    for &i in &positions {
        let name = &spec.state_names[i];
        panels.push(panel(name, &times, col(name)?, &pred, i, false));
    }
    for (k, name) in spec.input_names.iter().enumerate() {
        panels.push(panel(name, &times, col(name)?, &pred, k, true));
    }
    let title = format!(
        "{} seed {}: trial {last} on the plant vs the model's {particles}-particle prediction",
        run.method, run.seed
    );
    let t_end = times.last().copied().unwrap_or(1.0);
    write_png(file, |tmp| {
        let root = BitMapBackend::new(tmp, (1000, 300 * panels.len() as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(&title, ("sans-serif", 20)).map_err(err)?;
        let c = colour(m);
        for (k, (area, pn)) in root
            .split_evenly((panels.len(), 1))
            .iter()
            .zip(&panels)
            .enumerate()
        {
            let values = pn
                .plant
                .iter()
                .map(|v| v.1)
                .chain(pn.band.iter().flat_map(|b| [b.1, b.2]));
            let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
            let (lo, hi) = padded(lo, hi);
            let mut chart = ChartBuilder::on(area)
                .margin(10)
                .x_label_area_size(32)
                .y_label_area_size(64)
                .build_cartesian_2d(0.0..t_end, lo..hi)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .y_desc(pn.name.as_str())
                .draw()
                .map_err(err)?;
            let mut band: Vec<(f64, f64)> = pn.band.iter().map(|b| (b.0, b.2)).collect();
            band.extend(pn.band.iter().rev().map(|b| (b.0, b.1)));
            chart
                .draw_series(std::iter::once(Polygon::new(band, c.mix(0.2).filled())))
                .map_err(err)?
                .label("model: 5–95 % of particles")
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], c.mix(0.2).filled()));
            chart
                .draw_series(LineSeries::new(pn.mean.clone(), c.stroke_width(2)))
                .map_err(err)?
                .label("model: particle mean")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
            chart
                .draw_series(LineSeries::new(pn.plant.clone(), BLACK.stroke_width(2)))
                .map_err(err)?
                .label("plant")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
            if k > 0 {
                continue; // one legend, on the first panel, says it for all
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(err)?;
        }
        root.present().map_err(err)?;
        Ok(())
    })
}
