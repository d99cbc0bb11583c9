//! How long work reports its progress. Libraries call a [`Progress`] they are handed and
//! never touch the terminal; the CLI implements it with bars, tests with a [`Recorder`], and
//! `()` reports nothing.

use std::sync::Mutex;

/// Progress callbacks, all optional. `Sync` so work spread over threads can report.
pub trait Progress: Sync {
    /// A phase begins (`loading`, `features`, `stage 1 epoch 3/50`, ...).
    fn phase(&self, _name: &str) {}
    /// `done` of `total` units of the current phase are finished (`total` 0: not known in
    /// advance); `item` names the last unit or says how it went (a sequence, `loss 0.12`).
    fn step(&self, _done: u64, _total: u64, _item: &str) {}
    /// Something worth telling (a phase's result, a fallback taken).
    fn note(&self, _text: &str) {}
}

impl Progress for () {}

impl<P: Progress + ?Sized> Progress for &P {
    fn phase(&self, name: &str) {
        (**self).phase(name)
    }
    fn step(&self, done: u64, total: u64, item: &str) {
        (**self).step(done, total, item)
    }
    fn note(&self, text: &str) {
        (**self).note(text)
    }
}

/// One reported event, as a [`Recorder`] keeps it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Event {
    Phase(String),
    Step { done: u64, total: u64, item: String },
    Note(String),
}

/// Keeps every event, for tests and for callers that report after the fact.
#[derive(Debug, Default)]
pub struct Recorder {
    events: Mutex<Vec<Event>>,
}

impl Recorder {
    pub fn new() -> Recorder {
        Recorder::default()
    }

    /// The events so far, in the order they were reported.
    pub fn events(&self) -> Vec<Event> {
        self.events
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// The steps' `(done, total, item)` so far.
    pub fn steps(&self) -> Vec<(u64, u64, String)> {
        self.events()
            .into_iter()
            .filter_map(|e| match e {
                Event::Step { done, total, item } => Some((done, total, item)),
                _ => None,
            })
            .collect()
    }

    /// The phases' names so far.
    pub fn phases(&self) -> Vec<String> {
        self.events()
            .into_iter()
            .filter_map(|e| match e {
                Event::Phase(name) => Some(name),
                _ => None,
            })
            .collect()
    }

    fn push(&self, event: Event) {
        self.events
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(event);
    }
}

impl Progress for Recorder {
    fn phase(&self, name: &str) {
        self.push(Event::Phase(name.to_string()));
    }
    fn step(&self, done: u64, total: u64, item: &str) {
        self.push(Event::Step {
            done,
            total,
            item: item.to_string(),
        });
    }
    fn note(&self, text: &str) {
        self.push(Event::Note(text.to_string()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn work(progress: &dyn Progress) {
        progress.phase("count");
        for i in 1..=3 {
            progress.step(i, 3, &format!("item {i}"));
        }
        progress.note("done");
    }

    #[test]
    fn recorder_keeps_events_in_order_and_unit_reports_nothing() {
        let recorder = Recorder::new();
        work(&recorder);
        work(&());
        assert_eq!(recorder.phases(), ["count"]);
        assert_eq!(recorder.steps().len(), 3);
        assert_eq!(recorder.steps()[2], (3, 3, "item 3".to_string()));
        assert_eq!(
            recorder.events().last(),
            Some(&Event::Note("done".to_string()))
        );
    }

    #[test]
    fn reports_from_threads() {
        let recorder = Recorder::new();
        std::thread::scope(|s| {
            for t in 0..4 {
                let r = &recorder;
                s.spawn(move || r.step(t, 4, "thread"));
            }
        });
        assert_eq!(recorder.steps().len(), 4);
    }
}
