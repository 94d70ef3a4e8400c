//! Small, dependency-free optimisers on `Vec<f64>` parameters: L-BFGS (for GP
//! hyperparameters) and Adam (the MC-PILCO reference's optimiser).
//!
//! argmin's math backends do not support nalgebra 0.35, and the
//! problems here are small (tens of parameters) with cheap exact gradients, so an
//! L-BFGS of our own is the cleanest choice: with a backtracking Armijo line search
//! (the default) or a strong-Wolfe one (bracketing and cubic zoom, Nocedal & Wright
//! Algorithms 3.5–3.6); `ebpilco bench fit` compares them on GP fits.

use crate::observer::{Observer, Progress};

/// A differentiable objective.
///
/// Rosenbrock's function, minimised by [`Lbfgs`] with each line search; the kit's
/// [`check_objective`](crate::testing::check_objective) compares the gradient with
/// Richardson-extrapolated central differences first:
///
/// ```
/// use ebpilco_api::optim::{Lbfgs, LineSearch, Objective, Stop};
///
/// struct Rosenbrock;
/// impl Objective for Rosenbrock {
///     fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
///         let (a, b) = (1.0 - x[0], x[1] - x[0] * x[0]);
///         grad[0] = -2.0 * a - 400.0 * x[0] * b;
///         grad[1] = 200.0 * b;
///         a * a + 100.0 * b * b
///     }
/// }
///
/// ebpilco_api::testing::check_objective(&mut Rosenbrock, &[-1.2, 1.0], 1e-6);
/// for line_search in [LineSearch::Armijo, LineSearch::StrongWolfe] {
///     let lbfgs = Lbfgs { line_search, max_iterations: 500, ..Lbfgs::default() };
///     let min = lbfgs.minimize(&mut Rosenbrock, &[-1.2, 1.0], "rosenbrock", &mut ebpilco_api::observer::Silent);
///     assert!((min.x[0] - 1.0).abs() < 1e-4 && (min.x[1] - 1.0).abs() < 1e-4, "{line_search:?}: {min:?}");
///     assert!(matches!(min.stop, Stop::Gradient | Stop::Value), "{min:?}");
/// }
/// ```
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

/// The line search of [`Lbfgs`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LineSearch {
    /// Backtracking from the unit step (halving, a tenth after a non-finite value)
    /// until the Armijo condition `f(x + αd) ≤ f(x) + 10⁻⁴ α ∇f·d` holds.
    #[default]
    Armijo,
    /// A step meeting the strong Wolfe conditions (`c₁ = 10⁻⁴`, `c₂ = 0.9`): the
    /// Armijo condition and `|∇f(x + αd)·d| ≤ c₂ |∇f(x)·d|`, found by expanding the
    /// step until a bracket, then cubic interpolation inside it; the curvature pairs
    /// it keeps then always have `sᵀy > 0`.
    StrongWolfe,
}

impl LineSearch {
    /// Whether this is the default ([`LineSearch::Armijo`]), left out of written configs.
    pub fn is_armijo(&self) -> bool {
        *self == LineSearch::Armijo
    }
}

/// Limited-memory BFGS with a line search ([`LineSearch`]).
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
    /// The line search (left out of a written config at its default).
    #[serde(skip_serializing_if = "LineSearch::is_armijo")]
    pub line_search: LineSearch,
}

impl Default for Lbfgs {
    fn default() -> Self {
        Lbfgs {
            memory: 10,
            max_iterations: 200,
            gradient_tolerance: 1e-6,
            value_tolerance: 1e-10,
            line_search: LineSearch::Armijo,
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
            let mut line = Line {
                f,
                x: &x,
                value,
                slope,
                d: &d,
                x_new: &mut x_new,
                g_new: &mut g_new,
                evaluations: &mut evaluations,
            };
            let accepted = match self.line_search {
                LineSearch::Armijo => line.armijo(),
                LineSearch::StrongWolfe => line.strong_wolfe(),
            };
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

/// One line search along `d` from `x` (value `value`, slope `∇f·d = slope < 0`);
/// `x_new` and `g_new` end at the accepted point.
struct Line<'a> {
    f: &'a mut dyn Objective,
    x: &'a [f64],
    value: f64,
    slope: f64,
    d: &'a [f64],
    x_new: &'a mut [f64],
    g_new: &'a mut [f64],
    evaluations: &'a mut usize,
}

/// Sufficient-decrease and curvature constants of the strong Wolfe conditions.
const C1: f64 = 1e-4;
const C2: f64 = 0.9;

impl Line<'_> {
    /// `(f, ∇f·d)` at `x + step·d`, leaving `x_new` and `g_new` there.
    fn eval(&mut self, step: f64) -> (f64, f64) {
        for i in 0..self.x.len() {
            self.x_new[i] = self.x[i] + step * self.d[i];
        }
        let v = self.f.value_and_gradient(self.x_new, self.g_new);
        *self.evaluations += 1;
        (v, dot(self.g_new, self.d))
    }

    fn sufficient(&self, step: f64, v: f64) -> bool {
        v.is_finite() && v <= self.value + C1 * step * self.slope
    }

    /// Backtracking from the unit step until the Armijo condition holds.
    fn armijo(&mut self) -> Option<f64> {
        let mut step = 1.0;
        for _ in 0..40 {
            let (v, _) = self.eval(step);
            if self.sufficient(step, v) {
                return Some(v);
            }
            step *= if v.is_finite() { 0.5 } else { 0.1 };
        }
        None
    }

    /// A step meeting the strong Wolfe conditions: expand from the unit step until
    /// the interval `[previous, step]` brackets one, then zoom (Nocedal & Wright,
    /// Algorithms 3.5 and 3.6). A non-finite value shrinks the step towards the last
    /// good one.
    fn strong_wolfe(&mut self) -> Option<f64> {
        let (mut prev, mut v_prev, mut dv_prev) = (0.0, self.value, self.slope);
        let mut step = 1.0;
        for i in 0..40 {
            let (v, dv) = self.eval(step);
            if !v.is_finite() {
                step = prev + 0.1 * (step - prev);
                continue;
            }
            if !self.sufficient(step, v) || (i > 0 && v >= v_prev) {
                return self.zoom((prev, v_prev, dv_prev), (step, v, dv));
            }
            if dv.abs() <= -C2 * self.slope {
                return Some(v);
            }
            if dv >= 0.0 {
                return self.zoom((step, v, dv), (prev, v_prev, dv_prev));
            }
            (prev, v_prev, dv_prev) = (step, v, dv);
            step *= 2.0;
        }
        None
    }

    /// Algorithm 3.6: `lo` meets sufficient decrease and has the lower value of the
    /// two; the bracket shrinks by safeguarded cubic interpolation. Ends at a strong
    /// Wolfe point, or after 30 trials at `lo` when it is a step at all.
    fn zoom(&mut self, mut lo: (f64, f64, f64), mut hi: (f64, f64, f64)) -> Option<f64> {
        for _ in 0..30 {
            let step = cubic_minimizer(lo, hi);
            let (v, dv) = self.eval(step);
            if !self.sufficient(step, v) || v >= lo.1 {
                hi = (step, v, dv);
            } else {
                if dv.abs() <= -C2 * self.slope {
                    return Some(v);
                }
                if dv * (hi.0 - lo.0) >= 0.0 {
                    hi = lo;
                }
                lo = (step, v, dv);
            }
            if (hi.0 - lo.0).abs() < 1e-12 * lo.0.abs().max(1e-12) {
                break;
            }
        }
        if lo.0 > 0.0 {
            let (v, _) = self.eval(lo.0);
            return Some(v);
        }
        None
    }
}

/// The minimiser of the cubic through `(a, f_a, f'_a)` and `(b, f_b, f'_b)`, kept
/// at least a tenth of the interval from either end (bisection when the cubic has
/// no minimiser there or a value is not finite).
fn cubic_minimizer((a, fa, da): (f64, f64, f64), (b, fb, db): (f64, f64, f64)) -> f64 {
    let (lo, hi) = (a.min(b), a.max(b));
    let margin = 0.1 * (hi - lo);
    let mid = 0.5 * (a + b);
    if !(fa.is_finite() && fb.is_finite() && da.is_finite() && db.is_finite()) {
        return mid;
    }
    let d1 = da + db - 3.0 * (fa - fb) / (a - b);
    let disc = d1 * d1 - da * db;
    if disc < 0.0 {
        return mid;
    }
    let d2 = (b - a).signum() * disc.sqrt();
    let t = b - (b - a) * (db + d2 - d1) / (db - da + 2.0 * d2);
    if t.is_finite() {
        t.clamp(lo + margin, hi - margin)
    } else {
        mid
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
        for line_search in [LineSearch::Armijo, LineSearch::StrongWolfe] {
            let opt = Lbfgs {
                max_iterations: 500,
                line_search,
                ..Default::default()
            };
            let mut rec = Recorder::default();
            let m = opt.minimize(&mut Rosenbrock, &[-1.2, 1.0, -0.5, 0.8], "rosenbrock", &mut rec);
            assert!(m.value < 1e-12, "{line_search:?}: {m:?}");
            assert!(
                m.x.iter().all(|v| (v - 1.0).abs() < 1e-5),
                "{line_search:?}: {m:?}"
            );
            assert_eq!(rec.progress.len(), m.iterations);
        }
    }

    /// The strong-Wolfe search ends at a step meeting both conditions, on a line
    /// where the unit step is far too short (expansion) and one where it is far too
    /// long (zoom), and leaves `x_new`, `g_new` at the accepted point.
    #[test]
    fn the_strong_wolfe_search_meets_both_conditions() {
        // f(x) = x⁴/4 − x along d = 1 from 0: slope −1, minimum at 1.
        struct Quartic;
        impl Objective for Quartic {
            fn value_and_gradient(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
                g[0] = x[0].powi(3) - 1.0;
                x[0].powi(4) / 4.0 - x[0]
            }
        }
        for (scale, what) in [(0.01, "expansion"), (50.0, "zoom")] {
            let (x, d) = ([0.0], [scale]);
            let (mut x_new, mut g_new, mut evaluations) = ([0.0], [0.0], 0);
            let mut f = Quartic;
            let mut line = Line {
                f: &mut f,
                x: &x,
                value: 0.0,
                slope: -scale,
                d: &d,
                x_new: &mut x_new,
                g_new: &mut g_new,
                evaluations: &mut evaluations,
            };
            let v = line.strong_wolfe().expect(what);
            let step = x_new[0] / scale;
            assert!(
                v <= C1 * step * -scale,
                "{what}: sufficient decrease at step {step}"
            );
            assert!(
                (g_new[0] * scale).abs() <= C2 * scale,
                "{what}: curvature at step {step}"
            );
            assert_eq!(v, x_new[0].powi(4) / 4.0 - x_new[0], "{what}");
            assert_eq!(g_new[0], x_new[0].powi(3) - 1.0, "{what}");
        }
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
