//! The iteration loop and the [`TrajectoryOptimizer`] implementation.

use ebpilco_api::error::check_vector;
use ebpilco_api::model::not_fitted;
use ebpilco_api::{
    Cost, DynamicsModel, Error, Observer, Plan, Progress, Result, SystemSpec, TrajectoryOptimizer,
};

use crate::backward::{Policy, Scratch, backward};
use crate::config::Ilqr;
use crate::expansion::Expansion;
use crate::forward::{Rollout, Trajectory};
use crate::squash::{InputMaps, Squashing};

/// [`Plan::stop`] when the cost stopped improving by more than the tolerance.
const CONVERGED: &str = "converged";
/// [`Plan::stop`] when the iteration budget ran out.
const MAX_ITERATIONS: &str = "max iterations";
/// [`Plan::stop`] when no step helped even with the largest regularisation.
const GAMMA_EXHAUSTED: &str = "no improvement: regularisation exceeded gamma_max";

impl Ilqr {
    /// Checks the problem's shapes and values before anything runs; returns the
    /// model's spec and `R`'s diagonal.
    fn check_problem<'m>(
        &self,
        model: &'m dyn DynamicsModel,
        cost: &dyn Cost,
        x0: &[f64],
        steps: usize,
        initial: Option<&[Vec<f64>]>,
    ) -> Result<(&'m SystemSpec, Vec<f64>)> {
        self.check()?;
        let spec = model.spec().ok_or_else(|| not_fitted("Ilqr: the model"))?;
        // The squashing needs finite bounds with lower < upper, among others.
        spec.check()?;
        let (nx, nu) = (spec.state_dim(), spec.input_dim());
        if nu == 0 {
            return Err(Error::invalid(
                "input_names",
                "iLQR needs a system with at least one input",
            ));
        }
        // Binding a copy checks the cost against the model's system.
        cost.clone_cost().bind(spec)?;
        check_vector("initial state of Ilqr", x0, nx)?;
        if steps == 0 {
            return Err(Error::invalid("steps", "iLQR needs at least one step"));
        }
        if let Some(rows) = initial {
            if rows.len() != steps {
                return Err(Error::Dimension {
                    what: "initial raw inputs of Ilqr (rows)".into(),
                    expected: steps,
                    got: rows.len(),
                });
            }
            for (t, row) in rows.iter().enumerate() {
                check_vector(&format!("initial raw input {t} of Ilqr"), row, nu)?;
            }
        }
        Ok((spec, self.input_weights(nu)?))
    }

    /// `γ` raised after a failure; `None` once it would exceed `gamma_max`.
    fn raised(&self, gamma: f64) -> Option<f64> {
        let g = gamma * self.gamma_factor;
        (g <= self.gamma_max).then_some(g)
    }
}

/// Rows of `n` from a flat row-major buffer.
fn rows(flat: &[f64], n: usize) -> Vec<Vec<f64>> {
    flat.chunks_exact(n.max(1)).map(<[f64]>::to_vec).collect()
}

#[ebpilco_api::plugin(
    summary = "iLQR on a model's mean with tanh input squashing and eigenvalue-regularised Q_uu (the paper's GP-iLQR)",
    example = "type = \"Ilqr\"\nmax_iterations = 200\ntolerance = 1e-6\nsquash = true\nr_unsquashed = [0.001]\nalpha_factor = 0.5\nalpha_min = 1e-4\ngamma_init = 1e-6\ngamma_factor = 10.0\ngamma_min = 1e-6\ngamma_max = 1e10\n"
)]
impl TrajectoryOptimizer for Ilqr {
    fn check(&self, spec: &SystemSpec) -> Result<()> {
        Ilqr::check(self)?;
        self.input_weights(spec.input_dim()).map(|_| ())
    }

    fn optimize(
        &self,
        model: &dyn DynamicsModel,
        cost: &dyn Cost,
        x0: &[f64],
        steps: usize,
        initial: Option<&[Vec<f64>]>,
        observer: &mut dyn Observer,
    ) -> Result<Plan> {
        let (spec, r) = self.check_problem(model, cost, x0, steps, initial)?;
        let (nx, nu) = (spec.state_dim(), spec.input_dim());
        let maps = InputMaps::new(&spec.input_bounds, self.squash);

        // Every buffer of the loop, allocated once: the nominal trajectory and a
        // candidate (swapped on acceptance), the expansion, the policy, the scratch.
        let mut nominal = Trajectory::new(nx, nu, steps);
        let mut candidate = Trajectory::new(nx, nu, steps);
        let mut expansion = Expansion::new(nx, nu, steps);
        let mut policy = Policy::new(nx, nu, steps);
        let mut scratch = Scratch::new(nx, nu);
        let mut rollout = Rollout {
            model,
            cost,
            maps: &maps,
            r: &r,
            tape: model.new_tape(1)?,
            var: vec![0.0; nx],
        };

        let start = |t: usize, _x: &[f64], v: &mut [f64]| match initial {
            Some(rows) => v.copy_from_slice(&rows[t]),
            None => v.fill(0.0),
        };
        let j0 = rollout.run(x0, &mut nominal, start)?;
        if !j0.is_finite() {
            return Err(Error::Numerical {
                what: "Ilqr: initial rollout".into(),
                reason: "the states or the cost of the initial inputs are not finite".into(),
            });
        }
        let mut history = vec![j0];
        let mut gamma = self.gamma_init;
        let mut stop = MAX_ITERATIONS;
        // Whether `expansion` / `policy` belong to the current nominal trajectory.
        let (mut expanded, mut policy_current) = (false, false);

        for iteration in 0..self.max_iterations {
            if !expanded {
                expansion.update(model, cost, &maps, &r, &nominal)?;
                expanded = true;
            }
            let j = nominal.cost;
            if !backward(&expansion, gamma, self.tail_steps, &mut policy, &mut scratch) {
                policy_current = false;
                observer.progress(&Progress {
                    solver: "ilqr",
                    task: "plan",
                    iteration,
                    value: j,
                });
                match self.raised(gamma) {
                    Some(g) => gamma = g,
                    None => {
                        stop = GAMMA_EXHAUSTED;
                        break;
                    }
                }
                continue;
            }
            policy_current = true;

            // Backtracking: the largest α = α_f^i ≥ α_min that lowers the cost.
            let mut alpha = 1.0;
            let mut accepted = false;
            while alpha >= self.alpha_min {
                let (nom, pol) = (&nominal, &policy);
                let j_new = rollout.run(x0, &mut candidate, |t, x, v| {
                    let (k, gains) = (&pol.k[t * nu..(t + 1) * nu], &pol.gains[t * nu * nx..]);
                    let (x_nom, v_nom) = (nom.state(t), nom.raw(t));
                    for a in 0..nu {
                        let feedback: f64 = (0..nx).map(|i| gains[a * nx + i] * (x[i] - x_nom[i])).sum();
                        v[a] = v_nom[a] + alpha * k[a] + feedback;
                    }
                })?;
                if j_new < j {
                    accepted = true;
                    break;
                }
                alpha *= self.alpha_factor;
            }

            if accepted {
                std::mem::swap(&mut nominal, &mut candidate);
                let j_new = nominal.cost;
                history.push(j_new);
                expanded = false;
                policy_current = false;
                gamma = (gamma / self.gamma_factor).max(self.gamma_min);
                observer.progress(&Progress {
                    solver: "ilqr",
                    task: "plan",
                    iteration,
                    value: j_new,
                });
                if j - j_new <= self.tolerance * j.abs() {
                    stop = CONVERGED;
                    break;
                }
            } else {
                observer.progress(&Progress {
                    solver: "ilqr",
                    task: "plan",
                    iteration,
                    value: j,
                });
                // The local model promises less than the tolerance: nothing left to gain.
                if -policy.slope <= self.tolerance * j.abs() {
                    stop = CONVERGED;
                    break;
                }
                match self.raised(gamma) {
                    Some(g) => gamma = g,
                    None => {
                        stop = GAMMA_EXHAUSTED;
                        break;
                    }
                }
            }
        }

        // The plan's gains must belong to its nominal trajectory: recompute them if the
        // last accepted step moved the trajectory after the last backward pass.
        if !policy_current {
            if !expanded {
                expansion.update(model, cost, &maps, &r, &nominal)?;
            }
            while !backward(&expansion, gamma, self.tail_steps, &mut policy, &mut scratch) {
                gamma = self.raised(gamma).ok_or_else(|| Error::Numerical {
                    what: "Ilqr: backward pass for the final gains".into(),
                    reason: format!("non-finite values up to gamma_max = {}", self.gamma_max),
                })?;
            }
        }
        observer.message(&format!(
            "ilqr: {stop} after {} improvements, cost {:.6e} → {:.6e}",
            history.len() - 1,
            history[0],
            nominal.cost
        ));
        Ok(Plan {
            states: rows(&nominal.x, nx),
            inputs: rows(&nominal.u, nu),
            raw_inputs: rows(&nominal.v, nu),
            feedforward: rows(&policy.k, nu),
            gains: rows(&policy.gains, nu * nx),
            cost_history: history,
            stop: stop.to_string(),
        })
    }

    fn squash(&self, raw: f64, lower: f64, upper: f64) -> f64 {
        if self.squash {
            Squashing::new(lower, upper).value(raw)
        } else {
            raw
        }
    }

    fn unsquash(&self, applied: f64, lower: f64, upper: f64) -> f64 {
        if self.squash {
            Squashing::new(lower, upper).inverse(applied)
        } else {
            applied
        }
    }

    fn clone_optimizer(&self) -> Box<dyn TrajectoryOptimizer> {
        Box::new(self.clone())
    }
}
