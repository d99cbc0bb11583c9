//! The terminal side of [`hava::progress::Progress`]: the only place that draws bars
//! (hidden when stderr is not a terminal).

use std::sync::Mutex;
use std::time::Instant;

use hava::progress::Progress;
use indicatif::{ProgressBar, ProgressStyle};

pub fn bar(len: u64, label: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>10} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta} {msg}",
        )
        .expect("valid progress template")
        .progress_chars("=> "),
    );
    bar.set_prefix(label.to_string());
    bar
}

/// Phases as lines on stderr (with the seconds since the start), steps on a bar, notes as
/// lines above it.
pub struct Terminal {
    label: String,
    bar: Mutex<Option<ProgressBar>>,
    started: Instant,
}

impl Terminal {
    /// `label` prefixes the bar (the command's name).
    pub fn new(label: &str) -> Terminal {
        Terminal {
            label: label.to_string(),
            bar: Mutex::new(None),
            started: Instant::now(),
        }
    }

    /// Clears the current bar (the next step draws a new one).
    pub fn finish(&self) {
        if let Some(bar) = self.slot().take() {
            bar.finish_and_clear();
        }
    }

    fn slot(&self) -> std::sync::MutexGuard<'_, Option<ProgressBar>> {
        self.bar.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Progress for Terminal {
    fn phase(&self, name: &str) {
        self.finish();
        eprintln!("[{:>6.0} s] {name}", self.started.elapsed().as_secs_f64());
    }
    fn step(&self, done: u64, total: u64, item: &str) {
        let mut slot = self.slot();
        let bar = slot.get_or_insert_with(|| bar(0, &self.label));
        if total > 0 {
            bar.set_length(total);
            bar.set_position(done);
        } else {
            bar.inc(1);
        }
        bar.set_message(item.to_string());
    }
    fn note(&self, text: &str) {
        match self.slot().as_ref() {
            Some(bar) => bar.suspend(|| eprintln!("  {text}")),
            None => eprintln!("  {text}"),
        }
    }
}

impl Drop for Terminal {
    fn drop(&mut self) {
        self.finish();
    }
}
