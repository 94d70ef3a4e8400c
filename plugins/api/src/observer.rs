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
pub trait Observer {
    /// Called once per solver iteration.
    fn progress(&mut self, _progress: &Progress<'_>) {}
    /// Called with a free-form message (a phase starting, a fit summary).
    fn message(&mut self, _text: &str) {}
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
