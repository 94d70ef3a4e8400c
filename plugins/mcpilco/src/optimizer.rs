//! The MC-PILCO policy optimiser: Adam on the particle estimate of the expected
//! cumulative cost, with the reference's stopping and schedule.

use ebpilco_api::optim::Adam;
use ebpilco_api::{Cost, DynamicsModel, Error, Observer, Policy, Progress, Result, SystemSpec};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::parallel::ParallelStep;
use ebpilco_api::particles::Simulation;

/// Settings of MC-PILCO's policy optimisation (the reference's defaults).
///
/// Monitoring signal (reference): with `d_k = J_k − J_{k−1}`,
/// `E1 ← α E1 + (1−α) d`, `E2 ← α (E2 + (1−α)(d − E1_prev)²)`,
/// `R ← α R + (1−α) E1 / √E2`. After `min_step` steps, when the last `n_s` values of
/// `|R|` are all below the threshold (starting at `σ_s`), the learning rate halves
/// (down to `lr_min`), the threshold halves (down to 0.01), the dropout falls by
/// `dropout_reduction`, Adam restarts, and `min_step` moves `n_s` ahead; once the
/// learning rate is at `lr_min` the next trigger ends the optimisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct McPilco {
    /// Particles `M`.
    pub particles: usize,
    /// Initial learning rate.
    pub lr: f64,
    /// Smallest learning rate.
    pub lr_min: f64,
    /// Optimisation steps of the first MC-PILCO trial.
    pub first_steps: usize,
    /// Optimisation steps of later trials.
    pub steps: usize,
    /// Initial dropout probability of the policy's basis functions.
    pub dropout: f64,
    /// Dropout reduction at each schedule trigger.
    pub dropout_reduction: f64,
    /// Filter constant `α` of the monitoring signal.
    pub alpha: f64,
    /// Initial threshold `σ_s` on `|R|`.
    pub threshold: f64,
    /// Window `n_s` of the monitoring test.
    pub window: usize,
    /// Steps before the first schedule trigger.
    pub min_step: usize,
    /// Particle blocks evaluated in parallel (each with its own random stream, so
    /// results depend on this number, not on the machine's core count).
    pub blocks: usize,
    /// Multiply each Adam step by the policy's [`Policy::parameter_scales`] (for the
    /// RBF policy: centres move in units of their lengthscale). Off in the reference;
    /// on for a pretrained policy, whose narrow basis functions make a centre step of
    /// `lr` throw the policy out of its basin.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub scaled_steps: bool,
    /// Divergence guard: when the last step's particle cost exceeds `revert_ratio`
    /// times the lowest one of the optimisation, end with the parameters of that
    /// lowest cost instead of the last ones. 0 (default, the reference): always the
    /// last parameters. A pretrained policy's sharp basis can drift out of its basin
    /// over thousands of steps (EB seed 6, second MC-PILCO trial: 7.9 → 40.1 in 3619
    /// steps, plant cost 53) while a converged optimisation ends within noise of its
    /// best, so a ratio such as 1.2 only acts on a divergence.
    #[serde(skip_serializing_if = "is_zero")]
    pub revert_ratio: f64,
    /// Cliff guard, during the optimisation: when a step's particle cost exceeds
    /// `backtrack_ratio` times the lowest one so far, go back to the parameters of
    /// that lowest cost, halve the learning rate (not below `lr_min`) and restart
    /// Adam's moments, instead of stepping on from the worse point. 0 (default, the
    /// reference): off. A pretrained policy of a chaotic robot can sit in a narrow
    /// basin whose edge is a cliff — one step makes the swing-up fail for many
    /// particles at once and the cost jumps by a fifth — and Adam at a constant rate
    /// does not find its way back.
    #[serde(skip_serializing_if = "is_zero")]
    pub backtrack_ratio: f64,
    /// Std of the measurement noise the policy sees in the particle simulation, in the
    /// state's units: each particle's policy input is its state plus `N(0, std²)` per
    /// entry, drawn fresh each step, as on the plant the policy acts on measured
    /// states. 0 (default, the reference): the policy sees the particle's state. Set it
    /// to the `[rollout] noise_std` to optimise for the noisy loop the policy will run in.
    #[serde(skip_serializing_if = "is_zero")]
    pub measurement_noise: f64,
    /// Draw each particle's next state from the GP's predictive distribution of a
    /// measured state, the latent variance plus the fitted noise variance `σ_n²` (as
    /// PILCO's predictions), instead of the latent variance alone (false, default: the
    /// MC-PILCO reference). The particles then spread as the data the model was fitted
    /// on, which asks the policy for feedback that holds up under that spread.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub model_noise: bool,
    /// Acceptance test at the end of the optimisation: the parameters it ends with and
    /// the ones it started from are simulated on the same `accept_particles` fresh
    /// particles (the same initial states, model draws and measurement noise; no
    /// dropout), and the optimisation ends with its start unless its end costs less
    /// there. 0 (default, the reference): no test. Where the particle-cost estimate
    /// varies from step to step by more than the optimisation gains, the lowest
    /// estimate of a trial (what the guards return to) is as much luck as progress;
    /// the common draws compare the two policies without that luck.
    #[serde(skip_serializing_if = "is_zero_count")]
    pub accept_particles: usize,
    /// Simulate the same particles at every step of the optimisation: one seed, drawn
    /// from the trial's stream when the optimisation starts, gives every step the same
    /// initial states, model draws, measurement noise and dropout masks (PEGASUS's
    /// fixed scenarios). The particle cost then changes from step to step only because
    /// the parameters do, so the gradient is that of one deterministic objective and
    /// the guards compare costs without the draws' luck. False (default, the
    /// reference): fresh draws at every step.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub common_draws: bool,
    /// Plateau stop: every `plateau_window` steps, the mean particle cost of the last
    /// window is compared with the mean of the window before it, and the optimisation
    /// ends when it fell by less than `plateau_tolerance` of that earlier mean. 0
    /// (default, the reference): only the monitoring signal and the step budget end an
    /// optimisation. A policy pretrained on a controller starts near its optimum: most
    /// of its gain comes in the first hundred steps, and the reference's schedule needs
    /// at least `min_step + 2 × window` steps (604 by default) before it may stop.
    #[serde(skip_serializing_if = "is_zero_count")]
    pub plateau_window: usize,
    /// Relative fall of the windowed mean particle cost below which the plateau stop
    /// ([`McPilco::plateau_window`]) ends the optimisation, e.g. 0.005 for 0.5 %.
    #[serde(skip_serializing_if = "is_zero")]
    pub plateau_tolerance: f64,
}

/// Whether a count is at its "off" value of 0 (left out of a written config).
pub(crate) fn is_zero_count(v: &usize) -> bool {
    *v == 0
}

/// Whether a setting is at its "off" value of 0 (left out of a written config).
pub(crate) fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for McPilco {
    fn default() -> Self {
        McPilco {
            particles: 400,
            lr: 0.01,
            lr_min: 0.0025,
            first_steps: 2000,
            steps: 4000,
            dropout: 0.25,
            dropout_reduction: 0.125,
            alpha: 0.99,
            threshold: 0.08,
            window: 200,
            min_step: 200,
            blocks: 1,
            scaled_steps: false,
            revert_ratio: 0.0,
            backtrack_ratio: 0.0,
            measurement_noise: 0.0,
            model_noise: false,
            accept_particles: 0,
            common_draws: false,
            plateau_window: 0,
            plateau_tolerance: 0.0,
        }
    }
}

/// What a policy optimisation works on: the model, the cost, the plant's
/// interface, the initial-state distribution `N(x0_mean, diag(x0_std²))` and the number
/// of simulated steps.
#[derive(Clone, Copy)]
pub struct Task<'a> {
    /// The dynamics the particles follow.
    pub model: &'a dyn DynamicsModel,
    /// The cost of each step.
    pub cost: &'a dyn Cost,
    /// The plant's interface (for re-initialising the policy).
    pub spec: &'a SystemSpec,
    /// Mean of the initial state.
    pub x0_mean: &'a [f64],
    /// Standard deviation of each initial-state entry.
    pub x0_std: &'a [f64],
    /// Simulated steps per particle.
    pub steps: usize,
}

impl<'a> Task<'a> {
    /// The particle simulation of `policy` on this task.
    pub fn simulation(&self, policy: &'a dyn Policy) -> Simulation<'a> {
        Simulation {
            model: self.model,
            policy,
            cost: Some(self.cost),
            x0_mean: self.x0_mean,
            x0_std: self.x0_std,
        }
    }
}

/// What one policy optimisation did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OptimizationReport {
    /// Optimisation steps done.
    pub steps: usize,
    /// `(J, Σ_t std)` per step.
    pub costs: Vec<(f64, f64)>,
    /// Why it stopped.
    pub stop: String,
    /// Times the policy was re-initialised after NaN costs.
    pub reinitializations: usize,
    /// The step whose parameters the divergence guard ([`McPilco::revert_ratio`])
    /// restored, if it acted.
    pub reverted_to_step: Option<usize>,
    /// Times the cliff guard ([`McPilco::backtrack_ratio`]) went back to the best
    /// parameters.
    #[serde(default)]
    pub backtracks: usize,
    /// The acceptance test's particle costs ([`McPilco::accept_particles`]) of the
    /// start's and the end's parameters on their common draws, if it ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acceptance: Option<Acceptance>,
}

/// The two particle costs of [`McPilco::accept_particles`]'s test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Acceptance {
    /// The parameters the optimisation started from.
    pub start_cost: f64,
    /// The parameters it ended with (before the test).
    pub end_cost: f64,
}

impl Acceptance {
    /// Whether the optimisation ended with its start (the end did not cost less; a
    /// NaN end never wins).
    pub fn kept_start(&self) -> bool {
        self.end_cost.partial_cmp(&self.start_cost) != Some(std::cmp::Ordering::Less)
    }
}

/// Retries of a NaN cost with fresh noise before the policy is re-initialised.
const NAN_RETRIES: usize = 10;

impl McPilco {
    /// Checks the settings; an error names the first key that breaks its rule.
    pub fn check(&self) -> Result<()> {
        let rules: [(&str, bool, &str, String); 13] = [
            ("particles", self.particles > 0, "≥ 1", self.particles.to_string()),
            (
                "lr",
                self.lr > 0.0 && self.lr.is_finite(),
                "a finite number > 0",
                self.lr.to_string(),
            ),
            (
                "lr_min",
                self.lr_min > 0.0 && self.lr_min <= self.lr,
                "> 0 and ≤ lr",
                format!("{} (lr {})", self.lr_min, self.lr),
            ),
            (
                "dropout",
                (0.0..1.0).contains(&self.dropout),
                "in [0, 1)",
                self.dropout.to_string(),
            ),
            (
                "dropout_reduction",
                self.dropout_reduction >= 0.0 && self.dropout_reduction.is_finite(),
                "a finite number ≥ 0",
                self.dropout_reduction.to_string(),
            ),
            (
                "alpha",
                self.alpha > 0.0 && self.alpha < 1.0,
                "in (0, 1)",
                self.alpha.to_string(),
            ),
            (
                "threshold",
                self.threshold > 0.0 && self.threshold.is_finite(),
                "a finite number > 0",
                self.threshold.to_string(),
            ),
            ("window", self.window > 0, "≥ 1", self.window.to_string()),
            ("blocks", self.blocks > 0, "≥ 1", self.blocks.to_string()),
            (
                "revert_ratio",
                self.revert_ratio == 0.0 || (self.revert_ratio >= 1.0 && self.revert_ratio.is_finite()),
                "0 (off) or a finite number ≥ 1",
                self.revert_ratio.to_string(),
            ),
            (
                "backtrack_ratio",
                self.backtrack_ratio == 0.0
                    || (self.backtrack_ratio > 1.0 && self.backtrack_ratio.is_finite()),
                "0 (off) or a finite number > 1",
                self.backtrack_ratio.to_string(),
            ),
            (
                "measurement_noise",
                self.measurement_noise >= 0.0 && self.measurement_noise.is_finite(),
                "a finite number ≥ 0",
                self.measurement_noise.to_string(),
            ),
            (
                "plateau_tolerance",
                (0.0..1.0).contains(&self.plateau_tolerance),
                "in [0, 1) (a fraction of the windowed mean cost)",
                self.plateau_tolerance.to_string(),
            ),
        ];
        ebpilco_api::error::first_broken_rule("McPilco", &rules)
    }

    /// One forward pass with up to [`NAN_RETRIES`] fresh draws until the cost is finite.
    fn finite_forward(
        rollout: &mut ParallelStep,
        sim: &Simulation,
        p: f64,
        rng: &mut ChaCha8Rng,
    ) -> Result<Option<(f64, f64)>> {
        for _ in 0..NAN_RETRIES {
            let (j, s) = rollout.value(sim, p, rng)?;
            if j.is_finite() {
                return Ok(Some((j, s)));
            }
        }
        Ok(None)
    }

    /// Forward and backward with up to [`NAN_RETRIES`] fresh draws until the cost is finite.
    fn finite_value_and_gradient(
        rollout: &mut ParallelStep,
        sim: &Simulation,
        p: f64,
        rng: &mut ChaCha8Rng,
        grad: &mut [f64],
    ) -> Result<Option<(f64, f64)>> {
        for _ in 0..NAN_RETRIES {
            let (j, s) = rollout.value_and_gradient(sim, p, rng, grad)?;
            if j.is_finite() && grad.iter().all(|g| g.is_finite()) {
                return Ok(Some((j, s)));
            }
        }
        Ok(None)
    }

    /// Optimises `policy` (initialised) on `task`'s model for its `steps` states
    /// from `x0 ~ N(x0_mean, diag(x0_std²))` under its cost; `first` selects `first_steps`.
    pub fn optimize(
        &self,
        policy: &mut dyn Policy,
        task: &Task,
        first: bool,
        rng: &mut ChaCha8Rng,
        observer: &mut dyn Observer,
    ) -> Result<OptimizationReport> {
        let (model, spec) = (task.model, task.spec);
        self.check()?;
        let budget = if first { self.first_steps } else { self.steps };
        let mut rollout = ParallelStep::new(model, &*policy, self.particles, task.steps, self.blocks)?;
        rollout.set_measurement_std(self.measurement_noise);
        rollout.set_model_noise(model, self.model_noise)?;
        let mut report = OptimizationReport::default();
        let mut theta = policy.parameters();
        let mut grad = vec![0.0; theta.len()];
        let mut scales = vec![1.0; theta.len()];
        // With common draws every evaluation below restarts this stream; otherwise the
        // trial's stream runs on.
        let common = self.common_draws.then(|| ChaCha8Rng::seed_from_u64(rng.random()));

        // The reference's initial cost (it uses the trial's dropout despite its name).
        let mut c_prev = f64::NAN;
        for _ in 0..NAN_RETRIES {
            let sim = task.simulation(&*policy);
            let mut fixed = common.clone();
            let draws = fixed.as_mut().unwrap_or(&mut *rng);
            if let Some((j, _)) = Self::finite_forward(&mut rollout, &sim, self.dropout, draws)? {
                c_prev = j;
                break;
            }
            policy.reinitialize(spec, rng)?;
            report.reinitializations += 1;
        }
        if !c_prev.is_finite() {
            return Err(Error::Numerical {
                what: "MC-PILCO".into(),
                reason: "the cost stayed NaN after re-initialising".into(),
            });
        }
        theta = policy.parameters();
        let start_theta = theta.clone();

        let n_theta = theta.len();
        let restart = |s: &Self| (s.lr, s.dropout, s.threshold, s.min_step, Adam::new(n_theta, s.lr));
        let (mut lr, mut p, mut thr, mut min_step, mut adam) = restart(self);
        let (mut e1, mut e2, mut r) = (0.0f64, 0.0f64, 0.0f64);
        let mut r_hist: Vec<f64> = Vec::with_capacity(budget);
        // The divergence guard's best step: its cost, index and parameters (the
        // parameters the cost was evaluated at, before that step's update).
        let mut best = (f64::INFINITY, 0usize);
        let mut best_theta = theta.clone();
        let mut k = 0;
        while k < budget {
            let sim = task.simulation(&*policy);
            let mut fixed = common.clone();
            let draws = fixed.as_mut().unwrap_or(&mut *rng);
            let Some((j, spread)) = Self::finite_value_and_gradient(&mut rollout, &sim, p, draws, &mut grad)?
            else {
                // NaN after every retry: re-initialise and start the schedule over (the
                // reference keeps E2 and the previous cost).
                policy.reinitialize(spec, rng)?;
                report.reinitializations += 1;
                theta = policy.parameters();
                (lr, p, thr, min_step, adam) = restart(self);
                e1 = 0.0;
                r = 0.0;
                r_hist.clear();
                report.costs.clear();
                best = (f64::INFINITY, 0);
                k = 0;
                if report.reinitializations > NAN_RETRIES {
                    return Err(Error::Numerical {
                        what: "MC-PILCO".into(),
                        reason: "NaN costs after repeated re-initialisation".into(),
                    });
                }
                continue;
            };
            let d = j - c_prev;
            let e1_prev = e1;
            e1 = self.alpha * e1 + (1.0 - self.alpha) * d;
            e2 = self.alpha * (e2 + (1.0 - self.alpha) * (d - e1_prev).powi(2));
            r = self.alpha * r + (1.0 - self.alpha) * e1 / e2.sqrt().max(1e-300);
            c_prev = j;
            if j < best.0 {
                best = (j, k);
                best_theta.copy_from_slice(&theta);
            }
            report.costs.push((j, spread));
            observer.progress(&Progress {
                solver: "mc-pilco",
                task: "policy",
                iteration: k,
                value: j,
            });
            if let Some((before, last)) = self.plateau(&report.costs) {
                // The parameters are the ones this step's cost was evaluated at.
                report.steps = k + 1;
                report.stop = format!(
                    "plateau after {} steps: mean particle cost {last:.4} over the last {} steps, {before:.4} over the {} before",
                    k + 1,
                    self.plateau_window,
                    self.plateau_window
                );
                self.guard(policy, &best_theta, best, &mut report)?;
                self.accept(policy, task, &start_theta, rng, &mut report)?;
                return Ok(report);
            }
            if self.backtrack_ratio > 0.0 && j > self.backtrack_ratio * best.0 {
                // This step's gradient is of the worse point: drop it.
                theta.copy_from_slice(&best_theta);
                policy.set_parameters(&theta)?;
                lr = (lr * 0.5).max(self.lr_min);
                adam = Adam::new(n_theta, lr);
                report.backtracks += 1;
                observer.message(&format!(
                    "mc-pilco step {k}: particle cost {j:.3} > {} × best {:.3} (step {}): back to step {}, lr {lr:.2e}",
                    self.backtrack_ratio, best.0, best.1, best.1
                ));
                r_hist.push(r);
                k += 1;
                continue;
            }
            if self.scaled_steps {
                scales.fill(1.0);
                policy.parameter_scales(&mut scales);
                adam.step_scaled(&mut theta, &grad, &scales);
            } else {
                adam.step(&mut theta, &grad);
            }
            policy.set_parameters(&theta)?;
            // The reference's window ends one before the newest R.
            let stale = r_hist.len() >= self.window
                && r_hist[r_hist.len() - self.window..]
                    .iter()
                    .filter(|v| v.abs() < thr)
                    .count()
                    >= self.window;
            r_hist.push(r);
            if k > min_step && stale {
                if lr > self.lr_min {
                    lr = (lr * 0.5).max(self.lr_min);
                    thr = (thr * 0.5).max(0.01);
                    min_step = k + self.window;
                    adam = Adam::new(theta.len(), lr);
                    p = (p - self.dropout_reduction).max(0.0);
                } else {
                    report.steps = k + 1;
                    report.stop = format!("converged (monitoring signal) after {} steps", k + 1);
                    self.guard(policy, &best_theta, best, &mut report)?;
                    self.accept(policy, task, &start_theta, rng, &mut report)?;
                    return Ok(report);
                }
            }
            k += 1;
        }
        report.steps = budget;
        report.stop = format!("step budget {budget} reached");
        self.guard(policy, &best_theta, best, &mut report)?;
        self.accept(policy, task, &start_theta, rng, &mut report)?;
        Ok(report)
    }

    /// The plateau test ([`McPilco::plateau_window`]) on the costs so far: at the end
    /// of a window (and from the second one on), the means of the window before and of
    /// the last one when the last fell by less than the tolerance; `None` otherwise.
    fn plateau(&self, costs: &[(f64, f64)]) -> Option<(f64, f64)> {
        let w = self.plateau_window;
        if w == 0 || costs.len() < 2 * w || !costs.len().is_multiple_of(w) {
            return None;
        }
        let mean = |c: &[(f64, f64)]| c.iter().map(|c| c.0).sum::<f64>() / w as f64;
        let n = costs.len();
        let (before, last) = (mean(&costs[n - 2 * w..n - w]), mean(&costs[n - w..]));
        (before - last < self.plateau_tolerance * before.abs()).then_some((before, last))
    }

    /// The acceptance test ([`McPilco::accept_particles`]): restores `start_theta`
    /// unless the policy's current parameters cost less on common draws.
    fn accept(
        &self,
        policy: &mut dyn Policy,
        task: &Task,
        start_theta: &[f64],
        rng: &mut ChaCha8Rng,
        report: &mut OptimizationReport,
    ) -> Result<()> {
        if self.accept_particles == 0 {
            return Ok(());
        }
        let mut rollout = ParallelStep::new(
            task.model,
            &*policy,
            self.accept_particles,
            task.steps,
            self.blocks,
        )?;
        rollout.set_measurement_std(self.measurement_noise);
        rollout.set_model_noise(task.model, self.model_noise)?;
        // One seed from the trial's stream for both evaluations: common draws.
        let draws = ChaCha8Rng::seed_from_u64(rng.random());
        let end_theta = policy.parameters();
        let end_cost = rollout
            .value(&task.simulation(&*policy), 0.0, &mut draws.clone())?
            .0;
        policy.set_parameters(start_theta)?;
        let start_cost = rollout
            .value(&task.simulation(&*policy), 0.0, &mut draws.clone())?
            .0;
        let acceptance = Acceptance { start_cost, end_cost };
        if !acceptance.kept_start() {
            policy.set_parameters(&end_theta)?;
        }
        report.stop += &format!(
            "; acceptance on {} common particles: start {start_cost:.3}, end {end_cost:.3}: {}",
            self.accept_particles,
            if acceptance.kept_start() {
                "kept the start"
            } else {
                "kept the end"
            }
        );
        report.acceptance = Some(acceptance);
        Ok(())
    }

    /// The divergence guard: restores the best step's parameters when the last
    /// step's cost exceeds `revert_ratio` times the best one.
    fn guard(
        &self,
        policy: &mut dyn Policy,
        best_theta: &[f64],
        (best_j, best_k): (f64, usize),
        report: &mut OptimizationReport,
    ) -> Result<()> {
        let last_j = report.costs.last().map_or(f64::NAN, |c| c.0);
        if self.revert_ratio > 0.0 && last_j > self.revert_ratio * best_j {
            policy.set_parameters(best_theta)?;
            report.reverted_to_step = Some(best_k);
            report.stop +=
                &format!("; reverted to step {best_k} (particle cost {best_j:.3}, last {last_j:.3})");
        }
        Ok(())
    }
}
