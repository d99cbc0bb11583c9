//! Progress on the terminal: an indicatif bar per epoch (loss, frames/s, ETA) and a line
//! per epoch. Bars draw to stderr and hide themselves when it is not a terminal; lines go
//! through `tracing` so they land in logs either way.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How a run reports progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    bars: bool,
}

impl Progress {
    /// Bars on stderr when it is a terminal (indicatif hides them otherwise).
    pub fn terminal() -> Self {
        Self { bars: true }
    }

    /// No bars (tests, services); epoch lines still go to `tracing`.
    pub fn hidden() -> Self {
        Self { bars: false }
    }

    pub(crate) fn bar(&self, len: u64, prefix: &str) -> ProgressBar {
        if !self.bars {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} {msg} [{elapsed_precise} < {eta_precise}]",
            )
            .expect("progress template is valid")
            .progress_chars("=> "),
        );
        bar.set_prefix(prefix.to_string());
        bar
    }

    pub(crate) fn line(&self, text: &str) {
        tracing::info!("{text}");
    }
}
