//! A terminal progress display as an [`Observer`]: a spinner line with the phase,
//! the solver, its iteration and current value. indicatif hides it when stderr is
//! not a terminal, so logs and CI stay clean.

use ebpilco_api::{Observer, Progress};
use indicatif::{ProgressBar, ProgressStyle};

/// Shows the latest progress report on one updating line.
pub struct ProgressLine {
    bar: ProgressBar,
    phase: String,
}

impl Default for ProgressLine {
    fn default() -> Self {
        Self::new()
    }
}

impl ProgressLine {
    /// A spinner on stderr.
    pub fn new() -> Self {
        let bar = ProgressBar::new_spinner();
        bar.set_style(
            ProgressStyle::with_template("{spinner} {elapsed_precise} {msg}").expect("static template"),
        );
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        ProgressLine {
            bar,
            phase: String::new(),
        }
    }

    /// Removes the line.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Observer for ProgressLine {
    fn progress(&mut self, p: &Progress<'_>) {
        self.bar.set_message(format!(
            "{} | {} {}: iteration {} value {:.5}",
            self.phase, p.solver, p.task, p.iteration, p.value
        ));
    }

    fn message(&mut self, text: &str) {
        if text.starts_with("trial ") || text.starts_with("resuming") {
            self.phase = text.to_string();
            self.bar.set_message(self.phase.clone());
        }
    }
}
