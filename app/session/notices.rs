//! Messages: what went wrong (or right) in words, never a panic. The studio shows them as
//! toasts over its panels (they never push the layout down): news fades after a few
//! seconds, a warning after longer, an error stays until it is dismissed. A new lesson
//! starts with none of the last one's.

/// How serious a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warning,
    Error,
}

/// One message.
#[derive(Debug, Clone, PartialEq)]
pub struct Notice {
    pub level: Level,
    pub text: String,
    /// Seconds it has been shown.
    pub age_secs: f64,
}

impl Notice {
    /// How long it is shown before it fades away; `None`: until dismissed.
    pub fn lifetime_secs(&self) -> Option<f64> {
        match self.level {
            Level::Info => Some(INFO_SECS),
            Level::Warning => Some(WARNING_SECS),
            Level::Error => None,
        }
    }

    /// How visible it is now: 1, falling to 0 over its last second.
    pub fn opacity(&self) -> f32 {
        self.lifetime_secs().map_or(1.0, |l| {
            ((l - self.age_secs).clamp(0.0, FADE_SECS) / FADE_SECS) as f32
        })
    }
}

/// Seconds news is shown.
pub const INFO_SECS: f64 = 8.0;
/// Seconds a warning is shown.
pub const WARNING_SECS: f64 = 20.0;
/// The last seconds of a message, over which it fades.
const FADE_SECS: f64 = 1.0;
/// Messages kept in the history ([`Notices::texts`]).
const HISTORY: usize = 64;

/// The messages shown over the studio's panels, newest last, and the history of this
/// lesson's messages.
#[derive(Debug, Default)]
pub struct Notices {
    items: Vec<Notice>,
    history: Vec<Notice>,
}

impl Notices {
    pub fn push(&mut self, level: Level, text: impl Into<String>) {
        let text = crate::fsutil::printable_message(&text.into());
        match level {
            Level::Error => tracing::error!("{text}"),
            Level::Warning => tracing::warn!("{text}"),
            Level::Info => tracing::info!("{text}"),
        }
        let notice = Notice {
            level,
            text,
            age_secs: 0.0,
        };
        // The same message twice is shown once, for the time of the newer one.
        self.items.retain(|n| n.text != notice.text);
        self.items.push(notice.clone());
        if self.items.len() > 8 {
            self.items.remove(0);
        }
        self.history.push(notice);
        if self.history.len() > HISTORY {
            self.history.remove(0);
        }
    }

    /// Time passes: messages age, and those past their time are no longer shown.
    pub fn tick(&mut self, dt: f64) {
        for n in &mut self.items {
            n.age_secs += dt.max(0.0);
        }
        self.items
            .retain(|n| n.lifetime_secs().is_none_or(|l| n.age_secs < l));
    }

    /// Whether a shown message is on a clock (the UI keeps drawing while it fades).
    pub fn fading(&self) -> bool {
        self.items.iter().any(|n| n.lifetime_secs().is_some())
    }

    pub fn info(&mut self, text: impl Into<String>) {
        self.push(Level::Info, text);
    }

    pub fn warn(&mut self, text: impl Into<String>) {
        self.push(Level::Warning, text);
    }

    pub fn error(&mut self, text: impl Into<String>) {
        self.push(Level::Error, text);
    }

    pub fn items(&self) -> &[Notice] {
        &self.items
    }

    /// The texts of this lesson's messages, shown or faded, oldest first.
    pub fn texts(&self) -> Vec<String> {
        self.history.iter().map(|n| n.text.clone()).collect()
    }

    /// The messages shown and the history: a new lesson starts with none.
    pub fn clear(&mut self) {
        self.items.clear();
        self.history.clear();
    }

    /// Stops showing the message `text` (what it said is no longer so).
    pub fn remove(&mut self, text: &str) {
        self.items.retain(|n| n.text != text);
    }

    /// Removes message `i` (its ✖ was clicked).
    pub fn dismiss(&mut self, i: usize) {
        if i < self.items.len() {
            self.items.remove(i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn news_fades_warnings_later_and_errors_stay_until_dismissed() {
        let mut n = Notices::default();
        n.info("saved");
        n.warn("the sound stopped");
        n.error("not saved: disk full");
        n.tick(INFO_SECS - 0.5);
        assert_eq!(n.items().len(), 3);
        assert!((n.items()[0].opacity() - 0.5).abs() < 1e-6, "fading");
        n.tick(1.0);
        assert_eq!(n.items().len(), 2, "the news is gone");
        n.tick(WARNING_SECS);
        assert_eq!(n.items().len(), 1);
        assert_eq!(n.items()[0].level, Level::Error);
        n.tick(1e6);
        assert_eq!(n.items().len(), 1, "an error stays");
        assert!(!n.fading());
        n.dismiss(0);
        assert!(n.items().is_empty());
        // The history keeps what was said.
        assert_eq!(n.texts().len(), 3);
        // The same message again is shown once, afresh.
        n.info("saved");
        n.tick(INFO_SECS - 1.0);
        n.info("saved");
        assert_eq!(n.items().len(), 1);
        assert_eq!(n.items()[0].age_secs, 0.0);
    }
}
