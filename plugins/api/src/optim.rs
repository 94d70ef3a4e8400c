//! Small, dependency-free optimisers on `Vec<f64>` parameters: L-BFGS (for GP
//! hyperparameters) and Adam (the MC-PILCO reference's optimiser).
//!
//! argmin's math backends do not support nalgebra 0.35, and the
//! problems here are small (tens of parameters) with cheap exact gradients, so an
//! L-BFGS of our own with a backtracking Armijo line search is the cleanest choice.

use crate::observer::{Observer, Progress};

/// A differentiable objective.
pub trait Objective {
    /// The value at `x`, with the gradient written to `grad`. A non-finite value
    /// means "not evaluable here" (e.g. a failed factorisation): line searches back off.
    fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64;
}

/// Why a minimisation stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stop {
    /// The gradient norm fell below the tolerance.
    Gradient,
    /// The relative decrease of the value fell below the tolerance.
    Value,
    /// The iteration cap was reached.
    MaxIterations,
    /// No step along the search direction decreased the value.
    LineSearch,
    /// The objective was not finite at the starting point.
    NotFinite,
}

/// The outcome of a minimisation.
#[derive(Debug, Clone)]
pub struct Minimum {
    /// The best parameters found.
    pub x: Vec<f64>,
    /// The objective there.
    pub value: f64,
    /// Iterations done.
    pub iterations: usize,
    /// Objective evaluations done.
    pub evaluations: usize,
    /// Why it stopped.
    pub stop: Stop,
}

/// Limited-memory BFGS with a backtracking (Armijo) line search.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Lbfgs {
    /// Number of correction pairs kept.
    pub memory: usize,
    /// Iteration cap.
    pub max_iterations: usize,
    /// Stop when the gradient's max-norm is below this.
    pub gradient_tolerance: f64,
    /// Stop when `(f_old - f_new) / max(|f_old|, |f_new|, 1)` is below this.
    pub value_tolerance: f64,
}

impl Default for Lbfgs {
    fn default() -> Self {
        Lbfgs {
            memory: 10,
            max_iterations: 200,
            gradient_tolerance: 1e-6,
            value_tolerance: 1e-10,
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Lbfgs {
    /// Minimises `f` from `x0`, reporting each iteration to `observer` as `task`.
    pub fn minimize(
        &self,
        f: &mut dyn Objective,
        x0: &[f64],
        task: &str,
        observer: &mut dyn Observer,
    ) -> Minimum {
        let n = x0.len();
        let mut x = x0.to_vec();
        let mut g = vec![0.0; n];
        let mut value = f.value_and_gradient(&x, &mut g);
        let mut evaluations = 1;
        let done = |x: Vec<f64>, value, iterations, evaluations, stop| Minimum {
            x,
            value,
            iterations,
            evaluations,
            stop,
        };
        if !value.is_finite() {
            return done(x, value, 0, evaluations, Stop::NotFinite);
        }
        let (mut s_hist, mut y_hist): (Vec<Vec<f64>>, Vec<Vec<f64>>) = (Vec::new(), Vec::new());
        let mut rho: Vec<f64> = Vec::new();
        let (mut d, mut x_new, mut g_new) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let mut alpha_hist = vec![0.0; self.memory.max(1)];
        for iteration in 0..self.max_iterations {
            if g.iter().all(|v| v.abs() < self.gradient_tolerance) {
                return done(x, value, iteration, evaluations, Stop::Gradient);
            }
            // Two-loop recursion: d = -H g.
            d.iter_mut().zip(&g).for_each(|(d, g)| *d = -g);
            let k = s_hist.len();
            for i in (0..k).rev() {
                alpha_hist[i] = rho[i] * dot(&s_hist[i], &d);
                for (dj, yj) in d.iter_mut().zip(&y_hist[i]) {
                    *dj -= alpha_hist[i] * yj;
                }
            }
            let gamma = if k > 0 {
                dot(&s_hist[k - 1], &y_hist[k - 1]) / dot(&y_hist[k - 1], &y_hist[k - 1])
            } else {
                // First step: unit length in parameter space, a safe scale for log-parameters.
                1.0 / dot(&g, &g).sqrt().max(1.0)
            };
            d.iter_mut().for_each(|v| *v *= gamma);
            for i in 0..k {
                let beta = rho[i] * dot(&y_hist[i], &d);
                for (dj, sj) in d.iter_mut().zip(&s_hist[i]) {
                    *dj += (alpha_hist[i] - beta) * sj;
                }
            }
            let mut slope = dot(&g, &d);
            if slope >= 0.0 {
                // Not a descent direction (curvature went bad): restart from steepest descent.
                s_hist.clear();
                y_hist.clear();
                rho.clear();
                let scale = 1.0 / dot(&g, &g).sqrt().max(1.0);
                d.iter_mut().zip(&g).for_each(|(d, g)| *d = -g * scale);
                slope = dot(&g, &d);
            }
            // Backtracking line search with the Armijo condition.
            let mut step = 1.0;
            let mut accepted = None;
            for _ in 0..40 {
                for i in 0..n {
                    x_new[i] = x[i] + step * d[i];
                }
                let v = f.value_and_gradient(&x_new, &mut g_new);
                evaluations += 1;
                if v.is_finite() && v <= value + 1e-4 * step * slope {
                    accepted = Some(v);
                    break;
                }
                step *= if v.is_finite() { 0.5 } else { 0.1 };
            }
            let Some(v_new) = accepted else {
                return done(x, value, iteration, evaluations, Stop::LineSearch);
            };
            let s: Vec<f64> = x_new.iter().zip(&x).map(|(a, b)| a - b).collect();
            let y: Vec<f64> = g_new.iter().zip(&g).map(|(a, b)| a - b).collect();
            let sy = dot(&s, &y);
            if sy > 1e-12 * dot(&y, &y).max(1e-300) {
                if s_hist.len() == self.memory {
                    s_hist.remove(0);
                    y_hist.remove(0);
                    rho.remove(0);
                }
                s_hist.push(s);
                y_hist.push(y);
                rho.push(1.0 / sy);
            }
            let decrease = (value - v_new) / value.abs().max(v_new.abs()).max(1.0);
            std::mem::swap(&mut x, &mut x_new);
            std::mem::swap(&mut g, &mut g_new);
            value = v_new;
            observer.progress(&Progress {
                solver: "lbfgs",
                task,
                iteration,
                value,
            });
            if decrease < self.value_tolerance {
                return done(x, value, iteration + 1, evaluations, Stop::Value);
            }
        }
        done(x, value, self.max_iterations, evaluations, Stop::MaxIterations)
    }
}

/// Adam (Kingma & Ba) with PyTorch's defaults for the moment decays.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Learning rate.
    pub lr: f64,
    /// Decay of the first moment.
    pub beta1: f64,
    /// Decay of the second moment.
    pub beta2: f64,
    /// Added to the root of the second moment.
    pub eps: f64,
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
}

impl Adam {
    /// Adam for `n` parameters with learning rate `lr` and betas (0.9, 0.999), eps 1e-8.
    pub fn new(n: usize, lr: f64) -> Self {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    /// One update of `x` along `-grad`.
    pub fn step(&mut self, x: &mut [f64], grad: &[f64]) {
        self.update(x, grad, |_| 1.0);
    }

    /// One update with parameter `i`'s step multiplied by `scales[i]`. Adam's step is
    /// scale-free (about `lr` for every parameter whatever its size), so this is Adam
    /// on `x_i / scales[i]`: the step becomes relative to each parameter's own scale.
    pub fn step_scaled(&mut self, x: &mut [f64], grad: &[f64], scales: &[f64]) {
        self.update(x, grad, |i| scales[i]);
    }

    fn update(&mut self, x: &mut [f64], grad: &[f64], scale: impl Fn(usize) -> f64) {
        self.t += 1;
        let c1 = 1.0 - self.beta1.powi(self.t);
        let c2 = 1.0 - self.beta2.powi(self.t);
        for i in 0..x.len() {
            self.m[i] = self.beta1 * self.m[i] + (1.0 - self.beta1) * grad[i];
            self.v[i] = self.beta2 * self.v[i] + (1.0 - self.beta2) * grad[i] * grad[i];
            x[i] -= scale(i) * self.lr * (self.m[i] / c1) / ((self.v[i] / c2).sqrt() + self.eps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observer::{Recorder, Silent};

    struct Rosenbrock;
    impl Objective for Rosenbrock {
        fn value_and_gradient(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
            let mut f = 0.0;
            g.iter_mut().for_each(|v| *v = 0.0);
            for i in 0..x.len() - 1 {
                let (a, b) = (1.0 - x[i], x[i + 1] - x[i] * x[i]);
                f += a * a + 100.0 * b * b;
                g[i] += -2.0 * a - 400.0 * x[i] * b;
                g[i + 1] += 200.0 * b;
            }
            f
        }
    }

    #[test]
    fn lbfgs_solves_rosenbrock() {
        let opt = Lbfgs {
            max_iterations: 500,
            ..Default::default()
        };
        let mut rec = Recorder::default();
        let m = opt.minimize(&mut Rosenbrock, &[-1.2, 1.0, -0.5, 0.8], "rosenbrock", &mut rec);
        assert!(m.value < 1e-12, "{m:?}");
        assert!(m.x.iter().all(|v| (v - 1.0).abs() < 1e-5), "{m:?}");
        assert_eq!(rec.progress.len(), m.iterations);
    }

    #[test]
    fn lbfgs_backs_off_where_the_objective_is_not_finite() {
        // f = x² on x > -1, undefined below: the first full step overshoots into NaN.
        struct Walled;
        impl Objective for Walled {
            fn value_and_gradient(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
                g[0] = 2.0 * (x[0] - 0.5);
                if x[0] < -1.0 {
                    f64::NAN
                } else {
                    (x[0] - 0.5).powi(2)
                }
            }
        }
        let m = Lbfgs::default().minimize(&mut Walled, &[40.0], "walled", &mut Silent);
        assert!((m.x[0] - 0.5).abs() < 1e-6, "{m:?}");
    }

    #[test]
    fn adam_matches_its_first_step_formula() {
        // The first Adam step moves every coordinate by lr·sign(g) (up to eps).
        let mut adam = Adam::new(2, 0.01);
        let mut x = vec![1.0, -1.0];
        adam.step(&mut x, &[3.0, -0.2]);
        assert!((x[0] - 0.99).abs() < 1e-9 && (x[1] + 0.99).abs() < 1e-9, "{x:?}");
    }

    #[test]
    fn scaled_adam_is_adam_on_the_rescaled_parameters() {
        // f(x) = Σ a_i x_i²; Adam on y = x / s (gradient s·∂f/∂x) must give x = s·y.
        let (a, s) = ([1.0, 4.0, 0.3], [1.0, 0.2, 5.0]);
        let grad = |x: &[f64]| x.iter().zip(&a).map(|(x, a)| 2.0 * a * x).collect::<Vec<f64>>();
        let (mut scaled, mut plain) = (Adam::new(3, 0.01), Adam::new(3, 0.01));
        let mut x = vec![0.5, -1.0, 2.0];
        let mut y: Vec<f64> = x.iter().zip(&s).map(|(x, s)| x / s).collect();
        for _ in 0..200 {
            let gx = grad(&x);
            scaled.step_scaled(&mut x, &gx, &s);
            let xy: Vec<f64> = y.iter().zip(&s).map(|(y, s)| y * s).collect();
            let gy: Vec<f64> = grad(&xy).iter().zip(&s).map(|(g, s)| g * s).collect();
            plain.step(&mut y, &gy);
        }
        for i in 0..3 {
            // Only Adam's eps (1e-8, added to √v of differently scaled gradients) differs.
            assert!(
                (x[i] - s[i] * y[i]).abs() < 1e-7,
                "x {x:?}, s·y {:?}",
                [s[0] * y[0], s[1] * y[1], s[2] * y[2]]
            );
        }
        // The first scaled step moves coordinate i by lr·s_i.
        let mut first = Adam::new(3, 0.01);
        let x0 = [0.5, -1.0, 2.0];
        let mut z = x0.to_vec();
        first.step_scaled(&mut z, &grad(&x0), &s);
        for i in 0..3 {
            assert!(((x0[i] - z[i]).abs() - 0.01 * s[i]).abs() < 1e-9, "{z:?}");
        }
    }
}
