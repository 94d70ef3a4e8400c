//! A set of independent scalar GPs on the same features: the shared machinery of
//! [`crate::SpeedIntegrationGp`] and [`crate::FullStateGp`], which differ only in
//! what the GPs predict and how that becomes the next state.

use std::time::Instant;

use ebpilco_api::model::{FitReport, OutputFit};
use ebpilco_api::{Error, Observer, Result, SystemSpec};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::config::GpConfig;
use crate::features::FeatureMap;
use crate::fit::{FitSettings, fit_hyperparameters};
use crate::kernel::SeArd;
use crate::posterior::{Posterior, Scratch};
use crate::sod;

/// A warning when a fit left most of the targets' variance to noise: with a fixed
/// `signal_std` because the targets are on a larger scale than the prior (a
/// pendubot's velocity changes per step have a std near 10 rad/s; with `λ = 1` the
/// fit explains them as noise and the model predicts almost nothing), with a fitted
/// one because the optimiser stopped in that same poor optimum.
fn noise_fit_warning(task: &str, y: &[f64], hyper: &SeArd, train_signal: bool) -> Option<String> {
    let (mean, var) = crate::config::mean_and_variance(y);
    let rms = (var + mean * mean).sqrt();
    let explained = 1.0 - hyper.noise_std * hyper.noise_std / var;
    let to_noise = 100.0 * (1.0 - explained.max(0.0));
    if train_signal {
        return (explained < 0.5).then(|| {
            format!(
                "{task}: the fit leaves {to_noise:.0} % of the targets' variance to noise \
                 (noise_std {:.3}, targets' std {:.3}, signal_std {:.3}): a poor optimum of \
                 the marginal likelihood, or targets the features cannot explain",
                hyper.noise_std,
                var.sqrt(),
                hyper.signal_std
            )
        });
    }
    (rms > 3.0 * hyper.signal_std && explained < 0.9).then(|| {
        format!(
            "{task}: the targets' std is {:.3}, {:.1}× the fixed signal_std {:.3}, and the fit \
             leaves {to_noise:.0} % of their variance to noise (noise_std {:.3}); set [model] \
             train_signal = true, or signal_std near the targets' std",
            var.sqrt(),
            rms / hyper.signal_std,
            hyper.signal_std,
            hyper.noise_std
        )
    })
}

/// One GP of an ensemble.
#[derive(Debug, Clone)]
pub struct Output {
    /// What it predicts, e.g. `delta p_dot`.
    pub name: String,
    /// Its posterior.
    pub posterior: Posterior,
}

/// Fitted GPs sharing one feature map.
#[derive(Debug, Clone)]
pub struct Ensemble {
    /// The plant's spec.
    pub spec: SystemSpec,
    /// `(x, u)` → GP features.
    pub features: FeatureMap,
    /// One GP per predicted quantity.
    pub outputs: Vec<Output>,
}

/// A fit target: a name and one value per transition.
pub struct Target {
    /// E.g. `delta p_dot`.
    pub name: String,
    /// One target per transition.
    pub values: Vec<f64>,
}

/// Buffers of one batched ensemble prediction and its backward pass.
#[derive(Debug)]
pub struct EnsembleTape {
    cap: usize,
    /// Rows of the last prediction.
    pub m: usize,
    /// The states of the last prediction (`m × nx`).
    pub x: Vec<f64>,
    feat: Vec<f64>,
    d_feat: Vec<f64>,
    scratch: Vec<Scratch>,
    /// `∂L/∂(latent mean)` per output, `G × cap` (filled by the model's backward).
    pub g_mean: Vec<f64>,
    /// `∂L/∂(latent var)` per output, `G × cap`.
    pub g_var: Vec<f64>,
}

impl EnsembleTape {
    /// Latent mean of output `g` for particle `p` of the last prediction.
    pub fn mean(&self, g: usize, p: usize) -> f64 {
        self.scratch[g].mean[p]
    }

    /// The row capacity.
    pub fn capacity(&self) -> usize {
        self.cap
    }
}

impl Ensemble {
    /// Fits one GP per target on the transitions' features, as `config` says.
    /// `previous` supplies warm-start hyperparameters.
    pub fn fit(
        spec: &SystemSpec,
        states: &[Vec<f64>],
        inputs: &[Vec<f64>],
        targets: Vec<Target>,
        config: &GpConfig,
        previous: Option<&Ensemble>,
        observer: &mut dyn Observer,
    ) -> Result<(Ensemble, FitReport)> {
        config.check()?;
        let features = FeatureMap::new(spec);
        let dim = features.dim();
        if states.is_empty() {
            return Err(Error::invalid("GP fit", "no transitions to fit on"));
        }
        check_fit_size(states.len(), ebpilco_api::memory::total_bytes(), observer)?;
        let mut z = Vec::with_capacity(states.len() * dim);
        for (x, u) in states.iter().zip(inputs) {
            features.row(x, u, &mut z);
        }
        let names = features.names(spec);
        let mut outputs = Vec::with_capacity(targets.len());
        let mut report = FitReport::default();
        for (g, target) in targets.into_iter().enumerate() {
            let start = Instant::now();
            let warm = previous
                .filter(|_| config.warm_start)
                .and_then(|p| p.outputs.get(g))
                .map(|o| o.posterior.hyper.clone());
            let init = match warm {
                Some(h) if config.matches(&h, dim) => h,
                _ => config.initial(dim, &target.values)?,
            };
            let task = format!("GP {}", target.name);
            let (hyper, mut lml, iterations) = if config.train {
                let f = fit_hyperparameters(
                    &z,
                    &target.values,
                    &init,
                    FitSettings {
                        method: &config.optimizer,
                        min_noise_std: config.min_noise_std,
                        train_signal: config.train_signal,
                    },
                    &task,
                    observer,
                );
                (f.hyper, f.log_marginal_likelihood, f.iterations)
            } else {
                (init, f64::NAN, 0)
            };
            let kept: Vec<usize> = match &config.sod {
                Some(s) => sod::select(&z, dim, &hyper, s.std_threshold(&hyper)),
                None => (0..target.values.len()).collect(),
            };
            let zs: Vec<f64> = kept
                .iter()
                .flat_map(|&i| z[i * dim..(i + 1) * dim].iter().copied())
                .collect();
            let ys: Vec<f64> = kept.iter().map(|&i| target.values[i]).collect();
            let posterior = Posterior::new(hyper.clone(), zs, ys, &task)?;
            if !lml.is_finite() {
                lml = log_marginal_likelihood(&z, &target.values, &hyper);
            }
            if !lml.is_finite() {
                // No hyperparameters explain the data: a model saved now would predict
                // from its starting values as if fitted.
                return Err(Error::Numerical {
                    what: task,
                    reason: format!(
                        "the log marginal likelihood is {lml} at the fitted hyperparameters (lengthscales {:?}, signal std {}, noise std {}): the targets (std {:.3e}) cannot be fitted; check the data for extreme or repeated values",
                        hyper.lengthscales,
                        hyper.signal_std,
                        hyper.noise_std,
                        crate::config::mean_and_variance(&target.values).1.sqrt()
                    ),
                });
            }
            if config.train
                && let Some(w) = noise_fit_warning(&task, &target.values, &hyper, config.train_signal)
            {
                observer.warning(&w);
            }
            report.outputs.push(OutputFit {
                name: target.name.clone(),
                hyperparameters: hyper.named(&names),
                log_marginal_likelihood: lml,
                iterations,
                seconds: start.elapsed().as_secs_f64(),
                points: target.values.len(),
                points_kept: kept.len(),
            });
            observer.message(&format!(
                "{task}: {} of {} points, log ML {lml:.3}, {iterations} iterations, {:.3} s",
                kept.len(),
                target.values.len(),
                start.elapsed().as_secs_f64()
            ));
            outputs.push(Output {
                name: target.name,
                posterior,
            });
        }
        Ok((
            Ensemble {
                spec: spec.clone(),
                features,
                outputs,
            },
            report,
        ))
    }

    /// Fits one GP per state entry in `entries`, each on the change of that entry over
    /// a transition (`next[i] − x[i]`, named `delta <name>`).
    pub fn fit_state_deltas(
        spec: &SystemSpec,
        data: &ebpilco_api::Transitions,
        entries: &[usize],
        config: &GpConfig,
        previous: Option<&Ensemble>,
        observer: &mut dyn Observer,
    ) -> Result<(Ensemble, FitReport)> {
        data.check(spec)?;
        let targets = entries
            .iter()
            .map(|&i| Target {
                name: delta_name(spec, i),
                values: data
                    .states
                    .iter()
                    .zip(&data.next_states)
                    .map(|(x, y)| y[i] - x[i])
                    .collect(),
            })
            .collect();
        Self::fit(
            spec,
            &data.states,
            &data.inputs,
            targets,
            config,
            previous,
            observer,
        )
    }

    /// A tape for up to `cap` rows.
    pub fn tape(&self, cap: usize) -> EnsembleTape {
        let (d, g, nx) = (self.features.dim(), self.outputs.len(), self.spec.state_dim());
        EnsembleTape {
            cap,
            m: 0,
            x: vec![0.0; cap * nx],
            feat: vec![0.0; d * cap],
            d_feat: vec![0.0; d * cap],
            scratch: self.outputs.iter().map(|o| o.posterior.scratch(cap)).collect(),
            g_mean: vec![0.0; g * cap],
            g_var: vec![0.0; g * cap],
        }
    }

    /// Latent means and variances of every output for the `m` rows of `x`, `u`;
    /// the variances go to `var_out(g, p, v)`.
    pub fn predict(&self, x: &[f64], u: &[f64], m: usize, t: &mut EnsembleTape) -> Result<()> {
        if m > t.cap {
            return Err(Error::invalid(
                "GP prediction",
                format!("{m} rows do not fit a tape made for {}", t.cap),
            ));
        }
        t.m = m;
        let nx = self.spec.state_dim();
        t.x[..m * nx].copy_from_slice(&x[..m * nx]);
        self.features.batch(x, u, m, t.cap, &mut t.feat);
        for (o, s) in self.outputs.iter().zip(t.scratch.iter_mut()) {
            o.posterior.predict(&t.feat, m, s);
        }
        Ok(())
    }

    /// Latent variance of output `g`, particle `p`, of the last prediction on `t`.
    pub fn variance(&self, t: &EnsembleTape, g: usize, p: usize) -> f64 {
        self.outputs[g].posterior.variance(&t.scratch[g], p)
    }

    /// Backward from `t.g_mean`, `t.g_var` to the states and inputs: *adds* into
    /// `d_x` (`m × nx`) and `d_u` (`m × nu`).
    pub fn backward(&self, t: &mut EnsembleTape, d_x: &mut [f64], d_u: &mut [f64]) {
        let (m, cap) = (t.m, t.cap);
        t.d_feat.fill(0.0);
        for (g, (o, s)) in self.outputs.iter().zip(t.scratch.iter_mut()).enumerate() {
            let (gm, gv) = (&t.g_mean[g * cap..g * cap + m], &t.g_var[g * cap..g * cap + m]);
            o.posterior.backward(gm, gv, m, s, &mut t.d_feat);
        }
        self.features.backward(&t.x, m, cap, &t.d_feat, d_x, d_u);
    }
}

/// `log p(y)` of a GP with hyperparameters `h` on features `z`.
fn log_marginal_likelihood(z: &[f64], y: &[f64], h: &SeArd) -> f64 {
    use ebpilco_api::optim::Objective;
    let dim = h.lengthscales.len();
    let min_noise = (h.noise_std * 0.5).max(1e-300);
    let mut nll = crate::fit::NegLogLikelihood::new(z, y, dim, min_noise, true, h.signal_std)
        .with_polynomial(z, h.polynomial_degree());
    let theta = nll.to_theta(h);
    let mut g = vec![0.0; theta.len()];
    -nll.value_and_gradient(&theta, &mut g)
}

/// The serialised form of one fitted GP: hyperparameters and the kept training set.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredOutput {
    name: String,
    hyperparameters: SeArd,
    inputs: Vec<Vec<f64>>,
    targets: Vec<f64>,
}

/// The name of the GP that predicts the change of state entry `i`.
pub fn delta_name(spec: &SystemSpec, i: usize) -> String {
    format!("delta {}", spec.state_names[i])
}

/// Refuses a stored GP whose hyperparameters or training data cannot predict (a
/// hand-edited or corrupted model file): each error names the output and the key.
fn check_stored(o: &StoredOutput) -> Result<()> {
    let at = |key: String, why: String| Err(Error::invalid(format!("fitted GP {}: {key}", o.name), why));
    let h = &o.hyperparameters;
    if let Some((i, l)) = h
        .lengthscales
        .iter()
        .enumerate()
        .find(|(_, l)| !(l.is_finite() && **l > 0.0))
    {
        return at(
            format!("lengthscales[{}]", i + 1),
            format!("must be a positive finite number, got {l}"),
        );
    }
    if !(h.signal_std.is_finite() && h.signal_std > 0.0) {
        return at(
            "signal_std".into(),
            format!("must be a positive finite number, got {}", h.signal_std),
        );
    }
    if !(h.noise_std.is_finite() && h.noise_std >= 0.0) {
        return at(
            "noise_std".into(),
            format!("must be a finite number ≥ 0, got {}", h.noise_std),
        );
    }
    if let Some(p) = &h.polynomial {
        let mut values: Vec<f64> = p.linear.clone();
        values.push(p.offset);
        if let Some(q) = &p.quadratic {
            values.extend(q.a.iter().chain(&q.b));
        }
        if values.iter().any(|v| !v.is_finite()) {
            return at("polynomial".into(), "must hold finite numbers only".into());
        }
    }
    if o.inputs.is_empty() {
        return at(
            "inputs".into(),
            "a fitted GP needs at least one training input".into(),
        );
    }
    if let Some(r) = o.inputs.iter().position(|r| r.iter().any(|v| !v.is_finite())) {
        return at(
            format!("inputs[{}]", r + 1),
            "must hold finite numbers only".into(),
        );
    }
    if let Some(r) = o.targets.iter().position(|v| !v.is_finite()) {
        return at(
            format!("targets[{}]", r + 1),
            format!("must be a finite number, got {}", o.targets[r]),
        );
    }
    Ok(())
}

/// The serialised form of an ensemble.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredEnsemble {
    spec: SystemSpec,
    outputs: Vec<StoredOutput>,
}

impl Ensemble {
    fn to_stored(&self) -> StoredEnsemble {
        let dim = self.features.dim();
        StoredEnsemble {
            spec: self.spec.clone(),
            outputs: self
                .outputs
                .iter()
                .map(|o| StoredOutput {
                    name: o.name.clone(),
                    hyperparameters: o.posterior.hyper.clone(),
                    inputs: o.posterior.z.chunks(dim).map(<[f64]>::to_vec).collect(),
                    targets: o.posterior.y.clone(),
                })
                .collect(),
        }
    }

    fn from_stored(s: StoredEnsemble, expected: &dyn Fn(&SystemSpec) -> Result<Vec<String>>) -> Result<Self> {
        s.spec.check()?;
        // As many outputs as the model type predicts on this spec, in its order.
        let names = expected(&s.spec)?;
        let found: Vec<&str> = s.outputs.iter().map(|o| o.name.as_str()).collect();
        if found != names.iter().map(String::as_str).collect::<Vec<_>>() {
            return Err(Error::invalid(
                "outputs",
                format!(
                    "this model type needs {} fitted GP(s) on its spec ({}), the file has {} ({})",
                    names.len(),
                    names.join(", "),
                    found.len(),
                    found.join(", ")
                ),
            ));
        }
        let features = FeatureMap::new(&s.spec);
        let dim = features.dim();
        let mut outputs = Vec::with_capacity(s.outputs.len());
        for o in s.outputs {
            if o.hyperparameters.lengthscales.len() != dim
                || o.inputs.iter().any(|r| r.len() != dim)
                || o.inputs.len() != o.targets.len()
            {
                return Err(Error::invalid(
                    format!("fitted GP {}", o.name),
                    format!(
                        "needs {dim} lengthscales and {dim} features per training input, one target each"
                    ),
                ));
            }
            if o.hyperparameters
                .polynomial
                .as_ref()
                .is_some_and(|p| !p.has_dim(dim))
            {
                return Err(Error::invalid(
                    format!("fitted GP {}", o.name),
                    format!("its polynomial kernel part needs {dim} scales per factor"),
                ));
            }
            check_stored(&o)?;
            let z = o.inputs.concat();
            outputs.push(Output {
                posterior: Posterior::new(o.hyperparameters, z, o.targets, &o.name)?,
                name: o.name,
            });
        }
        Ok(Ensemble {
            spec: s.spec,
            features,
            outputs,
        })
    }
}

/// Serialises a GP model as its config's fields plus `fitted` (absent before a fit).
pub fn serialize_model<S: Serializer>(
    config: &GpConfig,
    fitted: Option<&Ensemble>,
    s: S,
) -> Result<S::Ok, S::Error> {
    use serde::ser::Error as _;
    let mut value = serde_json::to_value(config).map_err(S::Error::custom)?;
    if let (Some(map), Some(f)) = (value.as_object_mut(), fitted) {
        map.insert(
            "fitted".into(),
            serde_json::to_value(f.to_stored()).map_err(S::Error::custom)?,
        );
    }
    value.serialize(s)
}

/// Inverse of [`serialize_model`]: the config (unknown keys rejected) and, when a
/// `fitted` key is present, the rebuilt posterior.
///
/// `expected` gives the names of the outputs the model type fits on a spec (an error
/// when the spec does not suit the type); the stored outputs must be exactly those.
pub fn deserialize_model<'de, D: Deserializer<'de>>(
    d: D,
    expected: &dyn Fn(&SystemSpec) -> Result<Vec<String>>,
) -> Result<(GpConfig, Option<Ensemble>), D::Error> {
    use serde::de::Error as _;
    let mut map = serde_json::Map::<String, serde_json::Value>::deserialize(d)?;
    let fitted = map.remove("fitted");
    let config: GpConfig = serde_json::from_value(serde_json::Value::Object(map))
        .map_err(|e| D::Error::custom(non_finite_hint(e)))?;
    config.check().map_err(D::Error::custom)?;
    let fitted = match fitted {
        Some(v) => {
            let stored: StoredEnsemble =
                serde_json::from_value(v).map_err(|e| D::Error::custom(format!("fitted: {e}")))?;
            Some(
                Ensemble::from_stored(stored, expected)
                    .map_err(|e| D::Error::custom(format!("fitted: {e}")))?,
            )
        }
        None => None,
    };
    Ok((config, fitted))
}

/// The settings pass through a JSON value, which has no NaN or infinity: a config's
/// `nan` or `inf` arrives as `null`. Says so instead of serde's "invalid type: null".
fn non_finite_hint(e: serde_json::Error) -> String {
    let text = e.to_string();
    match text.strip_prefix("invalid type: null, expected ") {
        Some(expected) => {
            format!("expected {expected}, got a NaN, an infinity or null (numbers here must be finite)")
        }
        None => text,
    }
}

/// Points above which an exact fit warns that it may take minutes (each likelihood
/// evaluation factorises an n × n matrix, ~n³/3 flops).
const SLOW_FIT_POINTS: usize = 3000;

/// Refuses an exact fit on `n` points whose n × n matrices (the kernel, its Cholesky
/// factor and a workspace) exceed the machine's memory `total`, naming the most
/// points that fit; warns when the fit will be slow.
pub(crate) fn check_fit_size(n: usize, total: Option<f64>, observer: &mut dyn Observer) -> Result<()> {
    const COPIES: f64 = 3.0 * 8.0;
    let at_most = total.map_or(String::new(), |t| {
        format!("at most {} points fit", (t / COPIES).sqrt().floor())
    });
    ebpilco_api::memory::check_fits(
        "GP fit",
        &format!("an exact GP on {n} points"),
        (n as f64).powi(2) * COPIES,
        total,
        &format!("{at_most}: fit on fewer transitions (shorter or fewer trials)"),
    )?;
    if n > SLOW_FIT_POINTS {
        observer.warning(&format!(
            "an exact GP on {n} points: each of the fit's likelihood evaluations factorises a {n} × {n} matrix (~{:.0e} flops), so the fit may take minutes",
            (n as f64).powi(3) / 3.0
        ));
    }
    Ok(())
}

#[cfg(test)]
mod size_tests {
    use super::check_fit_size;
    use ebpilco_api::observer::Recorder;

    #[test]
    fn a_fit_larger_than_memory_is_refused_and_a_slow_one_warned() {
        let mut seen = Recorder::default();
        let err = check_fit_size(100_000, Some(25.0e9), &mut seen)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(
                "an exact GP on 100000 points needs about 240.0 GB, more than this machine's 25.0 GB"
            ) && err.contains("at most 32274 points fit"),
            "{err}"
        );
        check_fit_size(5_000, Some(25.0e9), &mut seen).unwrap();
        assert!(
            seen.warnings.iter().any(|w| w.contains("5000 × 5000")),
            "{:?}",
            seen.warnings
        );
        let mut quiet = Recorder::default();
        check_fit_size(900, Some(25.0e9), &mut quiet).unwrap();
        assert!(quiet.warnings.is_empty());
        // Unknown memory: nothing is refused.
        check_fit_size(100_000, None, &mut quiet).unwrap();
    }
}
