//! A terminal progress display as an [`Observer`]: a spinner line with the phase,
//! the solver, its iteration and current value. indicatif hides it when stderr is
//! not a terminal, so logs and CI stay clean.

use ebpilco_api::{Observer, Progress};
use indicatif::{ProgressBar, ProgressStyle};

/// Shows the latest progress report on one updating line.
pub struct ProgressLine {
    bar: ProgressBar,
    phase: String,
    /// Print a kept line every this many iterations of a solver (None: never).
    every: Option<usize>,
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
            every: None,
        }
    }

    /// Also keeps a line every `every` iterations of each solver (the MC-PILCO
    /// reference prints every 100 optimisation steps), so a long run leaves a trace in
    /// a log file as well as on a terminal.
    pub fn log_every(mut self, every: usize) -> Self {
        self.every = Some(every.max(1));
        self
    }

    fn keep(&self, line: &str) {
        // A hidden bar (stderr not a terminal, e.g. a `repeat` child's log.txt)
        // prints nothing, so write the line directly there.
        if self.bar.is_hidden() {
            eprintln!("{line}");
        } else {
            self.bar.println(line);
        }
    }

    /// Removes the line.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Observer for ProgressLine {
    fn progress(&mut self, p: &Progress<'_>) {
        let line = format!(
            "{} | {} {}: iteration {} value {:.5}",
            self.phase, p.solver, p.task, p.iteration, p.value
        );
        if self.every.is_some_and(|n| p.iteration.is_multiple_of(n)) {
            self.keep(&line);
        }
        self.bar.set_message(line);
    }

    fn message(&mut self, text: &str) {
        if self.every.is_some() {
            self.keep(text);
        }
    }

    fn phase(&mut self, text: &str) {
        self.phase = text.to_string();
        self.bar.set_message(self.phase.clone());
        self.message(text);
    }

    fn warning(&mut self, text: &str) {
        self.keep(&format!("warning: {text}"));
    }
}
