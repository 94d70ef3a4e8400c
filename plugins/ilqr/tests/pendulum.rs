//! A torque-limited pendulum swung up from hanging down (θ = 0) to upright (θ = π):
//! the torque bound is a third of what holding the pole horizontal needs, so the
//! plan must pump energy with several swings — a nonlinear, input-constrained
//! problem on which iLQR has to use its line search, regularisation and squashing.

use std::f64::consts::PI;

use ebpilco_api::model::{FitReport, Linearization, batch_rows};
use ebpilco_api::observer::Recorder;
use ebpilco_api::testing::{check_dynamics_model, check_trajectory_optimizer};
use ebpilco_api::{
    Bounds, Cost, CostExpansion, DynamicsModel, Error, Observer, Result, SystemSpec, Tape,
    TrajectoryOptimizer, Transitions,
};
use ebpilco_ilqr::Ilqr;
use serde::{Deserialize, Serialize};

/// `θ̈ = −(g/l) sin θ − b θ̇ + τ/(m l²)`, state `[θ, θ̇]`, torque `τ` saturated at
/// `±max_torque`, integrated by semi-implicit Euler in `substeps` steps per `dt`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Pendulum {
    spec: SystemSpec,
    gravity_over_length: f64,
    damping: f64,
    inverse_inertia: f64,
    max_torque: f64,
    substeps: usize,
}

impl Pendulum {
    fn new() -> Self {
        let max_torque = 3.0;
        Pendulum {
            spec: SystemSpec {
                state_names: vec!["theta".into(), "theta_dot".into()],
                input_names: vec!["torque".into()],
                dt: 0.05,
                input_bounds: vec![Bounds::symmetric(max_torque)],
                angles: vec![0],
                position_velocity: vec![ebpilco_api::PositionVelocity {
                    position: 0,
                    velocity: 1,
                }],
                chain: None,
            },
            gravity_over_length: 9.81,
            damping: 0.1,
            inverse_inertia: 1.0,
            max_torque,
            substeps: 5,
        }
    }

    /// The next state and its Jacobians `∂/∂x` (2×2, row-major) and `∂/∂τ`, chained
    /// through the substeps: each substep
    /// `ω' = ω + h (−(g/l) sin θ − b ω + τ/I)`, `θ' = θ + h ω'` has Jacobian
    /// `[[1 + h a, h d], [a, d]]` with `a = −h (g/l) cos θ`, `d = 1 − h b`.
    fn flow(&self, x: &[f64], torque: f64) -> ([f64; 2], [f64; 4], [f64; 2]) {
        let (clamped, gate) = if torque.abs() > self.max_torque {
            (torque.clamp(-self.max_torque, self.max_torque), 0.0)
        } else {
            (torque, 1.0)
        };
        let h = self.spec.dt / self.substeps as f64;
        let (mut th, mut w) = (x[0], x[1]);
        let (mut fx, mut fu) = ([1.0, 0.0, 0.0, 1.0], [0.0, 0.0]);
        for _ in 0..self.substeps {
            let a = -h * self.gravity_over_length * th.cos();
            let d = 1.0 - h * self.damping;
            let e = h * self.inverse_inertia * gate;
            w += h
                * (-self.gravity_over_length * th.sin() - self.damping * w + self.inverse_inertia * clamped);
            th += h * w;
            let j = [1.0 + h * a, h * d, a, d];
            fx = [
                j[0] * fx[0] + j[1] * fx[2],
                j[0] * fx[1] + j[1] * fx[3],
                j[2] * fx[0] + j[3] * fx[2],
                j[2] * fx[1] + j[3] * fx[3],
            ];
            fu = [
                j[0] * fu[0] + j[1] * fu[1] + h * e,
                j[2] * fu[0] + j[3] * fu[1] + e,
            ];
        }
        ([th, w], fx, fu)
    }
}

/// The rows of the last prediction.
struct PendulumTape {
    rows: Vec<([f64; 2], f64)>,
}

#[typetag::serde]
impl DynamicsModel for Pendulum {
    fn fit(
        &mut self,
        _spec: &SystemSpec,
        _data: &Transitions,
        _observer: &mut dyn Observer,
    ) -> Result<FitReport> {
        Ok(FitReport::default())
    }

    fn spec(&self) -> Option<&SystemSpec> {
        Some(&self.spec)
    }

    fn new_tape(&self, particles: usize) -> Result<Tape> {
        Ok(Box::new(PendulumTape {
            rows: Vec::with_capacity(particles),
        }))
    }

    fn predict(
        &self,
        x: &[f64],
        u: &[f64],
        tape: &mut Tape,
        mean: &mut [f64],
        var: &mut [f64],
    ) -> Result<()> {
        let m = batch_rows(&self.spec, x, u, &[mean, var])?;
        let t = tape
            .downcast_mut::<PendulumTape>()
            .ok_or_else(|| Error::invalid("Pendulum", "foreign tape"))?;
        t.rows.clear();
        for p in 0..m {
            let (next, _, _) = self.flow(&x[2 * p..2 * p + 2], u[p]);
            mean[2 * p..2 * p + 2].copy_from_slice(&next);
            t.rows.push(([x[2 * p], x[2 * p + 1]], u[p]));
        }
        var.fill(0.0);
        Ok(())
    }

    fn backward(
        &self,
        tape: &mut Tape,
        d_mean: &[f64],
        _d_var: &[f64],
        d_x: &mut [f64],
        d_u: &mut [f64],
    ) -> Result<()> {
        let t = tape
            .downcast_ref::<PendulumTape>()
            .ok_or_else(|| Error::invalid("Pendulum", "foreign tape"))?;
        for (p, (x, u)) in t.rows.iter().enumerate() {
            let (_, fx, fu) = self.flow(x, *u);
            let g = &d_mean[2 * p..2 * p + 2];
            d_x[2 * p] = g[0] * fx[0] + g[1] * fx[2];
            d_x[2 * p + 1] = g[0] * fx[1] + g[1] * fx[3];
            d_u[p] = g[0] * fu[0] + g[1] * fu[1];
        }
        Ok(())
    }

    fn linearize(&self, x: &[f64], u: &[f64]) -> Result<Linearization> {
        ebpilco_api::error::check_vector("state of Pendulum::linearize", x, 2)?;
        ebpilco_api::error::check_vector("input of Pendulum::linearize", u, 1)?;
        let (mean, f_x, f_u) = self.flow(x, u[0]);
        Ok(Linearization {
            mean: mean.to_vec(),
            var: vec![0.0; 2],
            f_x: f_x.to_vec(),
            f_u: f_u.to_vec(),
        })
    }

    fn clone_model(&self) -> Box<dyn DynamicsModel> {
        Box::new(self.clone())
    }
}

/// `w (1 − exp(−(θ − π)²/σ_θ² − θ̇²/σ_ω²)) + ½ r τ²`, terminal the same bell with weight
/// `w_f` and no torque term: the paper's saturating iLQR cost, for the pendulum (one
/// basin at θ = +π).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct SwingUpCost {
    weight: f64,
    terminal_weight: f64,
    angle_width: f64,
    speed_width: f64,
    torque_weight: f64,
}

impl SwingUpCost {
    /// `(bell, ∇bell, ∇²bell)` of `1 − exp(−g)` in `(θ, θ̇)`.
    fn bell(&self, x: &[f64]) -> (f64, [f64; 2], [f64; 4]) {
        let (a, b) = (1.0 / self.angle_width.powi(2), 1.0 / self.speed_width.powi(2));
        let (d, w) = (x[0] - PI, x[1]);
        let e = (-(a * d * d + b * w * w)).exp();
        let g = [2.0 * a * d, 2.0 * b * w];
        (
            1.0 - e,
            [e * g[0], e * g[1]],
            [
                e * (2.0 * a - g[0] * g[0]),
                -e * g[0] * g[1],
                -e * g[0] * g[1],
                e * (2.0 * b - g[1] * g[1]),
            ],
        )
    }

    fn scaled(&self, x: &[f64], weight: f64) -> (f64, Vec<f64>, Vec<f64>) {
        let (v, g, h) = self.bell(x);
        (
            weight * v,
            g.iter().map(|v| weight * v).collect(),
            h.iter().map(|v| weight * v).collect(),
        )
    }
}

#[typetag::serde]
impl Cost for SwingUpCost {
    fn bind(&mut self, spec: &SystemSpec) -> Result<()> {
        if spec.state_dim() != 2 || spec.input_dim() != 1 {
            return Err(Error::invalid("SwingUpCost", "needs 2 states and 1 input"));
        }
        Ok(())
    }

    fn value(&self, x: &[f64], u: &[f64]) -> f64 {
        self.weight * self.bell(x).0 + 0.5 * self.torque_weight * u[0] * u[0]
    }

    fn batch_backward(&self, x: &[f64], u: &[f64], d_c: &[f64], d_x: &mut [f64], d_u: &mut [f64]) {
        for (p, w) in d_c.iter().enumerate() {
            let (_, g, _) = self.bell(&x[2 * p..2 * p + 2]);
            d_x[2 * p] += w * self.weight * g[0];
            d_x[2 * p + 1] += w * self.weight * g[1];
            d_u[p] += w * self.torque_weight * u[p];
        }
    }

    fn expand(&self, x: &[f64], u: &[f64]) -> CostExpansion {
        let (v, c_x, c_xx) = self.scaled(x, self.weight);
        CostExpansion {
            value: v + 0.5 * self.torque_weight * u[0] * u[0],
            c_x,
            c_u: vec![self.torque_weight * u[0]],
            c_xx,
            c_uu: vec![self.torque_weight],
            c_ux: vec![0.0; 2],
        }
    }

    fn terminal(&self, x: &[f64], _nu: usize) -> f64 {
        self.terminal_weight * self.bell(x).0
    }

    fn expand_terminal(&self, x: &[f64], _nu: usize) -> CostExpansion {
        let (value, c_x, c_xx) = self.scaled(x, self.terminal_weight);
        CostExpansion {
            value,
            c_x,
            c_u: vec![],
            c_xx,
            c_uu: vec![],
            c_ux: vec![],
        }
    }

    fn clone_cost(&self) -> Box<dyn Cost> {
        Box::new(self.clone())
    }
}

fn swing_up_cost() -> SwingUpCost {
    SwingUpCost {
        weight: 1.0,
        terminal_weight: 100.0,
        angle_width: 1.0,
        speed_width: 4.0,
        torque_weight: 1e-3,
    }
}

#[test]
fn the_test_model_keeps_the_model_contract() {
    let points = vec![
        (vec![0.3, -1.0], vec![0.5]),
        (vec![2.5, 3.0], vec![-2.0]),
        (vec![-1.0, 0.2], vec![2.9]),
    ];
    check_dynamics_model(&Pendulum::new(), &points);
}

/// iLQR keeps the trajectory-optimiser contract on the nonlinear pendulum, with its
/// squashing and without (then the applied inputs are the raw ones and the
/// pendulum's own saturation limits the torque).
#[test]
fn ilqr_keeps_the_trajectory_optimizer_contract() {
    let (model, cost) = (Pendulum::new(), swing_up_cost());
    for squash in [true, false] {
        let ilqr = Ilqr {
            squash,
            ..Ilqr::default()
        };
        let plan = check_trajectory_optimizer(&ilqr, &model, &cost, &[0.0, 0.0], 60);
        assert!(plan.cost() < plan.cost_history[0], "squash {squash}: no descent");
    }
}

#[test]
fn swings_up_to_within_0_1_rad_of_upright() {
    let (model, cost) = (Pendulum::new(), swing_up_cost());
    let steps = 100; // 5 s
    let mut recorder = Recorder::default();
    let plan = Ilqr::default()
        .optimize(&model, &cost, &[0.0, 0.0], steps, None, &mut recorder)
        .unwrap();
    let last = plan.states.last().unwrap();
    let peak = plan.inputs.iter().flatten().fold(0.0f64, |m, u| m.max(u.abs()));
    eprintln!(
        "final state [{:.5}, {:.5}] (|θ − π| = {:.2e}), cost {:.4} → {:.4}, {} improvements, \
         {} iterations, stop {:?}, peak torque {peak:.4}",
        last[0],
        last[1],
        (last[0] - PI).abs(),
        plan.cost_history[0],
        plan.cost(),
        plan.cost_history.len() - 1,
        recorder.progress.len(),
        plan.stop
    );
    assert!((last[0] - PI).abs() < 0.1, "final θ = {}", last[0]);
    assert!(last[1].abs() < 0.5, "final θ̇ = {}", last[1]);
    // The torque bound held (tanh may round to it) and was needed.
    assert!(peak <= 3.0 && peak > 2.9, "peak torque {peak}");
    assert!(plan.cost_history.windows(2).all(|w| w[1] <= w[0]));
    // The plan is the model's rollout of its inputs.
    let mut x = vec![0.0, 0.0];
    for u in &plan.inputs {
        x = model.flow(&x, u[0]).0.to_vec();
    }
    assert!((x[0] - last[0]).abs() < 1e-12 && (x[1] - last[1]).abs() < 1e-12);
    // With the feedback gains the plan also rejects a small start error.
    let ilqr = Ilqr::default();
    let mut x = vec![0.05, 0.0];
    for t in 0..steps {
        let dx: Vec<f64> = (0..2).map(|i| x[i] - plan.states[t][i]).collect();
        let v = plan.raw_inputs[t][0] + plan.gains[t][0] * dx[0] + plan.gains[t][1] * dx[1];
        x = model.flow(&x, ilqr.squash(v, -3.0, 3.0)).0.to_vec();
    }
    eprintln!("with a 0.05 rad start error and feedback: final θ {:.5}", x[0]);
    assert!((x[0] - PI).abs() < 0.1, "closed loop final θ = {}", x[0]);
}
