//! Progress on a terminal (indicatif), a line per stage otherwise.

use std::io::IsTerminal;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

/// Reports stages: a bar or spinner on a terminal, one log line per stage when piped.
#[derive(Debug)]
pub struct Progress {
    terminal: bool,
    start: Instant,
    quiet: bool,
}

impl Default for Progress {
    fn default() -> Self {
        Progress::new()
    }
}

impl Progress {
    /// Starts the clock of the stage lines; bars only when standard error is a terminal.
    /// Silent on the quiet ranks of an MPI job ([`crate::QUIET`]).
    pub fn new() -> Progress {
        Progress { terminal: std::io::stderr().is_terminal(), start: Instant::now(), quiet: !crate::speaks() }
    }

    /// Logs a finished stage.
    pub fn stage(&self, message: &str) {
        if self.quiet {
            return;
        }
        eprintln!("[{:7.2}s] {message}", self.start.elapsed().as_secs_f64());
    }

    /// A bar of `total` steps (hidden when not on a terminal).
    pub fn bar(&self, total: u64, label: &str) -> ProgressBar {
        if !self.terminal || self.quiet {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template("{prefix:>12} [{bar:40}] {pos}/{len} {msg} ({elapsed}, eta {eta})")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_prefix(label.to_string());
        bar
    }

    /// A spinner that turns by itself while a phase without steps of its own runs
    /// (loading, meshing, building the ray-casting scene); finish it when the phase
    /// ends. Hidden when not on a terminal.
    pub fn working(&self, label: &str) -> ProgressBar {
        let bar = self.spinner(label);
        bar.enable_steady_tick(std::time::Duration::from_millis(100));
        bar
    }

    /// A spinner with a message (hidden when not on a terminal).
    pub fn spinner(&self, label: &str) -> ProgressBar {
        if !self.terminal || self.quiet {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::new_spinner();
        bar.set_style(
            ProgressStyle::with_template("{prefix:>12} {spinner} {msg} ({elapsed})").expect("valid template"),
        );
        bar.set_prefix(label.to_string());
        bar
    }
}
