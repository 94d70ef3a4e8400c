//! One observer trait through which every iterative solver reports progress (GP
//! fitting, iLQR, the policy optimiser), as argmin's observers do. Progress bars and
//! logs implement it; solvers take `&mut dyn Observer`.

/// One iteration of some solver.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    /// The solver (`"lbfgs"`, `"adam"`, `"ilqr"`, ...).
    pub solver: &'static str,
    /// What it is solving (`"GP p_dot"`, `"trial 3"`, ...).
    pub task: &'a str,
    /// Iteration number, from 0.
    pub iteration: usize,
    /// The objective after this iteration.
    pub value: f64,
}

/// Receives progress reports. Every method has a no-op default.
///
/// # Example
///
/// An observer that keeps the best value each solver reached, watching the shared
/// L-BFGS minimise a quadratic:
///
/// ```
/// use ebpilco_api::optim::{Lbfgs, Objective};
/// use ebpilco_api::{Observer, Progress};
///
/// #[derive(Default)]
/// struct Best(Vec<(&'static str, f64)>);
///
/// impl Observer for Best {
///     fn progress(&mut self, p: &Progress<'_>) {
///         match self.0.iter_mut().find(|(solver, _)| *solver == p.solver) {
///             Some((_, best)) => *best = best.min(p.value),
///             None => self.0.push((p.solver, p.value)),
///         }
///     }
/// }
///
/// struct Bowl;
/// impl Objective for Bowl {
///     fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
///         grad[0] = 2.0 * (x[0] - 3.0);
///         grad[1] = 20.0 * x[1];
///         (x[0] - 3.0).powi(2) + 10.0 * x[1] * x[1]
///     }
/// }
///
/// let lbfgs = Lbfgs {
///     memory: 5,
///     max_iterations: 100,
///     gradient_tolerance: 1e-10,
///     value_tolerance: 0.0,
///     ..Lbfgs::default()
/// };
/// let mut best = Best::default();
/// let found = lbfgs.minimize(&mut Bowl, &[0.0, 1.0], "bowl", &mut best);
/// assert!((found.x[0] - 3.0).abs() < 1e-6 && found.x[1].abs() < 1e-6);
/// assert_eq!(best.0[0].0, "lbfgs");
/// assert!(best.0[0].1 < 1e-10);
/// ```
pub trait Observer {
    /// Called once per solver iteration.
    fn progress(&mut self, _progress: &Progress<'_>) {}
    /// Called with a free-form message (a fit summary, a plan's cost).
    fn message(&mut self, _text: &str) {}
    /// Called when a new phase of the run begins (a trial, a resume), named by `text`;
    /// the reports that follow belong to it. By default a [`Self::message`].
    fn phase(&mut self, text: &str) {
        self.message(text);
    }
    /// Called when a solver finished but its result is likely not what the user
    /// wants (a GP that explains its data as noise, say). Terminal observers show
    /// these always, not only when logging.
    fn warning(&mut self, _text: &str) {}
}

/// An observer that ignores everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct Silent;

impl Observer for Silent {}

/// An observer that records every report (for tests and logs).
#[derive(Debug, Default, Clone)]
pub struct Recorder {
    /// `(solver, task, iteration, value)` per progress report.
    pub progress: Vec<(String, String, usize, f64)>,
    /// Messages in order.
    pub messages: Vec<String>,
    /// Warnings in order.
    pub warnings: Vec<String>,
}

impl Observer for Recorder {
    fn progress(&mut self, p: &Progress<'_>) {
        self.progress
            .push((p.solver.into(), p.task.into(), p.iteration, p.value));
    }
    fn message(&mut self, text: &str) {
        self.messages.push(text.into());
    }
    fn warning(&mut self, text: &str) {
        self.warnings.push(text.into());
    }
}
