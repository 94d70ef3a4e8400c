//! EB-MC-PILCO's policy pretraining from the last iLQR controller.

use std::time::Instant;

use ebpilco_api::rollout::InitialVariance;
use ebpilco_api::{
    BayesianPretrain, Demonstrations, Details, DynamicsModel, Error, Policy, Preparation, PretrainMethod,
    Result, Stage, SystemSpec, Tables, TrajectoryOptimizer, TrialContext, TrialMetrics, TrialOutput,
};
use ebpilco_policies::TimeVaryingLinear;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::prediction::{ParticleStart, Perturbations, simulate_particles};
use serde::{Deserialize, Serialize};

/// Which pretraining the stage does (the paper's comparison).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PretrainChoice {
    /// iLQR only explores; the policy keeps its initialisation.
    None,
    /// Exact least squares of the output weights.
    Mse,
    /// The paper's marginal-likelihood objective (weights, their prior, basis).
    Bayesian,
}

/// Before the first MC-PILCO trial (a stage with no trials of its own): fit the model
/// on all data, simulate the last iLQR controller — nominal plan, feedforward and
/// feedback gains, `u = s(v*_t + K_t (x − x*_t))` — on it for `trajectories`
/// trajectories from the initial-state distribution, sampling the model's posterior
/// at each step as MC-PILCO's particles do, and pretrain the experiment's policy on
/// the visited states and the controller's inputs ([`Policy::pretrain`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PretrainPolicy {
    /// `none`, `mse` or `bayesian`.
    pub method: PretrainChoice,
    /// Simulated trajectories (the paper: 10).
    pub trajectories: usize,
    /// Sample the model's posterior along the trajectories (false: follow its mean
    /// from the sampled initial states).
    pub sample: bool,
    /// Std (input units, N for the cart-pole) of noise added to the inputs applied in
    /// the simulation; the targets stay the controller's own inputs, so the dataset
    /// shows how the controller's feedback corrects deviations from its nominal path
    /// (DART-style noise injection). 0 (default, the paper): no noise.
    pub input_noise_std: f64,
    /// Plan once more with the trajectory optimiser on the model refitted to all data
    /// (zero-control start, as every iLQR plan after the first) and pretrain on that
    /// plan instead of the last exploration plan. The last plan was made before its
    /// own trial's data existed; when that trial failed on the plant, the refitted
    /// model predicts the failure and a policy copied from the plan inherits it. No
    /// trial is run for this plan. false (default): the last exploration plan, as
    /// the paper describes.
    pub replan: bool,
    /// With `replan = true`: seconds the replan looks past the trial's horizon (none,
    /// default: as long as the last exploration plan, i.e. its `plan_margin`). A
    /// finite-horizon plan's feedback gains fade over its last second or so (nothing
    /// is left to balance for), and a policy pretrained on gains that fade within the
    /// trial learns a balance that drifts; a margin longer than that fade keeps the
    /// demonstrated gains at their steady values to the trial's end.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replan_margin: Option<f64>,
    /// With `replan = true`: start the replan from the last exploration plan's raw
    /// inputs (cut or extended with zeros to the replan's length) instead of from zero
    /// control. iLQR is a local method: from zero control over a longer horizon it can
    /// settle on another, worse swing-up than the one the last trial tried; started
    /// from that one it refines it on the refitted model. False (default): zero control.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub replan_from_last: bool,
    /// A second trajectory optimiser (a `[stages.refine]` table of any optimiser type)
    /// run on the refitted model from the demonstrated plan's raw inputs (the
    /// replan's, or the last exploration plan's), same length; the controller
    /// demonstrated is then the refined plan. Started at a converged plan it keeps
    /// that swing-up and changes what differs in its own settings — e.g. an `Ilqr`
    /// with `tail_steps`, whose gains do not fade over the plan's end, where a
    /// longer replan from zero control could settle on another swing-up. It must
    /// squash as the experiment's `[optimizer]` does. None (default): no refinement.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refine: Option<Box<dyn TrajectoryOptimizer>>,
    /// Settings of the Bayesian objective.
    pub bayesian: BayesianPretrain,
    /// Relabelled neighbours of the demonstrations (off by default, the paper: the
    /// visited states only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relabel: Option<Relabel>,
}

/// DAgger-style relabelling with the iLQR feedback law as the expert: every visited
/// state is also shown `copies` times displaced by `N(0, var)` per entry, each labelled
/// with the controller's input at the displaced state and time. The visited states
/// alone form a thin tube (ten trajectories from a tiny initial spread), on which a
/// policy can match the controller's inputs without its feedback gains; the
/// neighbours teach the policy how the controller corrects a deviation, which is
/// what holds a balance against measurement noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Relabel {
    /// Displaced copies per visited state.
    pub copies: usize,
    /// Variance of the displacement, in the state's units squared: one number for
    /// every entry or one per state in the plant's state order.
    pub var: InitialVariance,
}

impl Relabel {
    /// `demos` with `copies` displaced, relabelled neighbours after each point; the
    /// points must be in time order, `per_step` consecutive points per time step.
    pub fn apply(
        &self,
        demos: &Demonstrations,
        per_step: usize,
        controller: &dyn Policy,
        rng: &mut ChaCha8Rng,
    ) -> Result<Demonstrations> {
        let (nx, nu) = (demos.nx, demos.nu);
        let std = self.var.stds_of("PretrainPolicy.relabel.var", nx)?;
        let mut out = Demonstrations::new(nx, nu);
        let (mut x, mut u) = (vec![0.0; nx], vec![0.0; nu]);
        for i in 0..demos.len() {
            let visited = &demos.states[i * nx..(i + 1) * nx];
            out.push(visited, &demos.inputs[i * nu..(i + 1) * nu]);
            for _ in 0..self.copies {
                for j in 0..nx {
                    let e: f64 = StandardNormal.sample(rng);
                    x[j] = visited[j] + std[j] * e;
                }
                controller.act(&x, i / per_step.max(1), &mut u)?;
                out.push(&x, &u);
            }
        }
        Ok(out)
    }
}

impl Default for PretrainPolicy {
    fn default() -> Self {
        PretrainPolicy {
            method: PretrainChoice::Bayesian,
            trajectories: 10,
            sample: true,
            input_noise_std: 0.0,
            replan: false,
            replan_margin: None,
            replan_from_last: false,
            refine: None,
            bayesian: BayesianPretrain::default(),
            relabel: None,
        }
    }
}

/// `trajectories` closed-loop trajectories of `controller` on `model` from `x0`,
/// `steps` states each, simulated as particles ([`simulate_particles`]); returns every
/// visited state with the controller's input there.
pub fn simulate_on_model(
    model: &dyn DynamicsModel,
    controller: &dyn Policy,
    x0: ParticleStart,
    steps: usize,
    perturb: Perturbations,
    rng: &mut ChaCha8Rng,
) -> Result<Demonstrations> {
    if steps == 0 {
        return Err(Error::invalid("PretrainPolicy", "needs at least one step"));
    }
    let particles = simulate_particles(model, controller, x0, steps, perturb, rng)?;
    let (nx, nu) = (x0.x0_mean.len(), model.spec().map_or(0, |s| s.input_dim()));
    let mut demos = Demonstrations::new(nx, nu);
    for t in 0..steps {
        for p in 0..x0.particles {
            demos.push(
                &particles.states[t][p * nx..(p + 1) * nx],
                &particles.inputs[t][p * nu..(p + 1) * nu],
            );
        }
    }
    Ok(demos)
}

/// What [`PretrainPolicy`] did, booked on the next trial's `metrics.json` (names
/// prefixed `pretrain_`, or `replan_` for the replan).
#[derive(Debug, Clone, PartialEq)]
pub struct PretrainMetrics {
    /// Demonstration points (visited states) fitted.
    pub points: usize,
    /// The fitted policy's input RMSE on them (input units).
    pub input_rmse: f64,
    /// The fit's final objective.
    pub objective: f64,
    /// The fit's iterations.
    pub iterations: usize,
    /// Seconds the fit took.
    pub seconds: f64,
    /// With `replan = true`: the replan's cost on the model and its iterations.
    pub replan: Option<(f64, usize)>,
    /// With `refine`: the refined plan's cost on the model and its iterations.
    pub refine: Option<(f64, usize)>,
}

/// The refinement starts from the experiment optimiser's raw (pre-squash) inputs, so
/// both must squash alike: checked on load from [`Tables`] and again when the stage
/// runs with the optimiser it is given.
fn same_squash(refine_squashes: bool, optimizer_squashes: bool) -> Result<()> {
    if refine_squashes == optimizer_squashes {
        return Ok(());
    }
    Err(Error::invalid(
        "PretrainPolicy.refine",
        format!(
            "must squash as the experiment's [optimizer] does (its `squash` setting: {optimizer_squashes}, \
             the refinement's: {refine_squashes}): it starts from that optimiser's raw inputs"
        ),
    ))
}

impl TrialMetrics for PretrainMetrics {
    fn entries(&self) -> Vec<(&'static str, Option<f64>)> {
        vec![
            ("pretrain_points", Some(self.points as f64)),
            ("pretrain_input_rmse", Some(self.input_rmse)),
            ("pretrain_objective", Some(self.objective)),
            ("pretrain_iterations", Some(self.iterations as f64)),
            ("pretrain_seconds", Some(self.seconds)),
            ("replan_cost", self.replan.map(|(c, _)| c)),
            ("replan_iterations", self.replan.map(|(_, k)| k as f64)),
            ("refine_cost", self.refine.map(|(c, _)| c)),
            ("refine_iterations", self.refine.map(|(_, k)| k as f64)),
        ]
    }

    fn from_details(d: &Details) -> Option<Self> {
        Some(PretrainMetrics {
            points: d.get("pretrain_points")? as usize,
            input_rmse: d.get("pretrain_input_rmse")?,
            objective: d.get("pretrain_objective")?,
            iterations: d.get("pretrain_iterations")? as usize,
            seconds: d.get("pretrain_seconds")?,
            replan: d
                .pair("replan_cost", "replan_iterations")
                .map(|(c, k)| (c, k as usize)),
            refine: d
                .pair("refine_cost", "refine_iterations")
                .map(|(c, k)| (c, k as usize)),
        })
    }
}

#[ebpilco_api::plugin(
    summary = "EB-MC-PILCO: before the next stage, pretrain the policy on the last iLQR controller simulated on the model (none | mse | bayesian)",
    example = "type = \"PretrainPolicy\"\nmethod = \"bayesian\"\ntrajectories = 10\n"
)]
impl Stage for PretrainPolicy {
    fn trials(&self) -> usize {
        0
    }

    fn learns_from_earlier_trials(&self) -> bool {
        true
    }

    fn bind(&mut self, spec: &SystemSpec) -> Result<()> {
        if let Some(refiner) = &self.refine {
            refiner
                .check(spec)
                .map_err(|e| Error::invalid("PretrainPolicy.refine", e.to_string()))?;
        }
        Ok(())
    }

    fn check(&self, tables: Tables) -> Result<()> {
        tables.require(
            "PretrainPolicy",
            &["[model]", "[optimizer]", "[policy]"],
            "it replays the last iLQR plan on the model and fits the policy to it",
        )?;
        if self.trajectories == 0 {
            return Err(Error::invalid(
                "PretrainPolicy",
                "trajectories must be at least 1",
            ));
        }
        if !(self.input_noise_std >= 0.0 && self.input_noise_std.is_finite()) {
            return Err(Error::invalid(
                "PretrainPolicy.input_noise_std",
                format!("must be a finite number ≥ 0, got {}", self.input_noise_std),
            ));
        }
        if let Some(m) = self.replan_margin {
            if !(m.is_finite() && m >= 0.0) {
                return Err(Error::invalid(
                    "PretrainPolicy.replan_margin",
                    format!("must be a finite number ≥ 0 (s), got {m}"),
                ));
            }
            if !self.replan {
                return Err(Error::invalid(
                    "PretrainPolicy.replan_margin",
                    "needs replan = true (it is the replan's look past the horizon)",
                ));
            }
        }
        if self.replan_from_last && !self.replan {
            return Err(Error::invalid(
                "PretrainPolicy.replan_from_last",
                "needs replan = true (it is where the replan starts)",
            ));
        }
        if let Some(refiner) = &self.refine {
            tables.require(
                "PretrainPolicy.refine",
                &["[cost]"],
                "the refinement minimises the experiment's planning cost",
            )?;
            same_squash(refiner.squashes(), tables.optimizer_squashes)?;
        }
        if let Some(relabel) = &self.relabel {
            if relabel.copies == 0 {
                return Err(Error::invalid(
                    "PretrainPolicy.relabel.copies",
                    "must be at least 1 (leave [relabel] out for the visited states alone)",
                ));
            }
            // The count per state is checked against the plant when the stage runs.
            let n = match &relabel.var {
                InitialVariance::Same(_) => 1,
                InitialVariance::PerState(v) => v.len(),
            };
            relabel.var.stds_of("PretrainPolicy.relabel.var", n)?;
        }
        // Checked whatever the method, so that switching `method` to bayesian later
        // cannot surface a bad key only after the exploration trials.
        self.bayesian.check()
    }

    fn prepare(&mut self, ctx: TrialContext<'_>) -> Result<Preparation> {
        if self.method == PretrainChoice::None {
            return Ok(Preparation::default());
        }
        let model = ctx
            .model
            .ok_or_else(|| Error::invalid("PretrainPolicy", "needs [model]"))?;
        let optimizer = ctx
            .optimizer
            .ok_or_else(|| Error::invalid("PretrainPolicy", "needs [optimizer]"))?;
        let plan = ctx.shared.last_plan.as_ref().ok_or_else(|| {
            Error::invalid(
                "PretrainPolicy",
                "no iLQR plan yet: put an IlqrExploration stage before it",
            )
        })?;
        let policy = ctx
            .shared
            .policy
            .as_mut()
            .ok_or_else(|| Error::invalid("PretrainPolicy", "needs [policy] in the config"))?;

        let start = Instant::now();
        model.fit(ctx.spec, ctx.data, ctx.observer)?;
        let fit_seconds = start.elapsed().as_secs_f64();

        let start = Instant::now();
        let x_mean = ctx.rollout.mean(&ctx.plant.rest_state());
        let mut replan_metrics = None;
        let replanned;
        let plan = if self.replan {
            let cost = ctx.cost.ok_or_else(|| {
                Error::invalid("PretrainPolicy", "replan = true needs [cost] in the config")
            })?;
            let steps = match self.replan_margin {
                Some(margin) => ctx.steps + (margin / ctx.spec.dt).round() as usize,
                None => plan.steps(),
            };
            let start_inputs = self
                .replan_from_last
                .then(|| plan.warm_start(steps, ctx.spec.input_dim()));
            replanned = optimizer.optimize(
                &*model,
                cost,
                &x_mean,
                steps,
                start_inputs.as_deref(),
                ctx.observer,
            )?;
            ctx.observer.message(&format!(
                "replanned on the refitted model: cost {:.3} in {} iterations ({})",
                replanned.cost(),
                replanned.iterations(),
                replanned.stop
            ));
            replan_metrics = Some((replanned.cost(), replanned.iterations()));
            &replanned
        } else {
            plan
        };
        let mut refine_metrics = None;
        let refined;
        let plan = match &self.refine {
            Some(refiner) => {
                same_squash(refiner.squashes(), optimizer.squashes())?;
                let cost = ctx
                    .cost
                    .ok_or_else(|| Error::invalid("PretrainPolicy", "refine needs [cost] in the config"))?;
                refined = refiner.optimize(
                    &*model,
                    cost,
                    &x_mean,
                    plan.steps(),
                    Some(&plan.raw_inputs),
                    ctx.observer,
                )?;
                ctx.observer.message(&format!(
                    "refined the plan: cost {:.3} → {:.3} in {} iterations ({})",
                    plan.cost(),
                    refined.cost(),
                    refined.iterations(),
                    refined.stop
                ));
                refine_metrics = Some((refined.cost(), refined.iterations()));
                &refined
            }
            None => plan,
        };
        let controller = TimeVaryingLinear::from_plan(plan, &ctx.spec.input_bounds, optimizer.squashes())?;
        let demos = simulate_on_model(
            &*model,
            &controller,
            ParticleStart {
                particles: self.trajectories,
                x0_mean: &x_mean,
                x0_std: &ctx.rollout.x0_var.stds(x_mean.len())?,
            },
            ctx.steps,
            Perturbations {
                sample_model: self.sample,
                input_noise_std: self.input_noise_std,
            },
            ctx.rng,
        )?;
        let demos = match &self.relabel {
            Some(relabel) => relabel.apply(&demos, self.trajectories, &controller, ctx.rng)?,
            None => demos,
        };
        let method = match self.method {
            PretrainChoice::Mse => PretrainMethod::Mse,
            _ => PretrainMethod::Bayesian(self.bayesian.clone()),
        };
        let report = policy.pretrain(&demos, &method, ctx.observer)?;
        ctx.observer.message(&format!(
            "pretrained on {} points: input RMSE {:.3}, {} iterations, {:.2} s",
            report.points, report.input_rmse, report.iterations, report.seconds
        ));
        Ok(Preparation {
            fit_seconds,
            optimize_seconds: start.elapsed().as_secs_f64(),
            details: Details::of(&PretrainMetrics {
                points: report.points,
                input_rmse: report.input_rmse,
                objective: report.objective,
                iterations: report.iterations,
                seconds: report.seconds,
                replan: replan_metrics,
                refine: refine_metrics,
            }),
        })
    }

    fn run_trial(&mut self, _ctx: TrialContext<'_>) -> Result<TrialOutput> {
        Err(Error::invalid(
            "PretrainPolicy",
            "has no trials; the runner calls prepare before the next stage",
        ))
    }

    fn clone_stage(&self) -> Box<dyn Stage> {
        Box::new(self.clone())
    }
}
