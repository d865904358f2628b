//! Dismissible messages: what went wrong (or right) in words, never a panic.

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
}

/// The messages shown above the studio's panels, newest last.
#[derive(Debug, Default)]
pub struct Notices {
    items: Vec<Notice>,
}

impl Notices {
    pub fn push(&mut self, level: Level, text: impl Into<String>) {
        let text = crate::fsutil::printable_message(&text.into());
        match level {
            Level::Error => tracing::error!("{text}"),
            Level::Warning => tracing::warn!("{text}"),
            Level::Info => tracing::info!("{text}"),
        }
        // The same message twice is shown once.
        if !self.items.iter().any(|n| n.text == text) {
            self.items.push(Notice { level, text });
        }
        if self.items.len() > 8 {
            self.items.remove(0);
        }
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

    /// The messages' texts, oldest first.
    pub fn texts(&self) -> Vec<String> {
        self.items.iter().map(|n| n.text.clone()).collect()
    }

    pub fn clear(&mut self) {
        self.items.clear();
    }

    /// Removes message `i` (its ✖ was clicked).
    pub fn dismiss(&mut self, i: usize) {
        if i < self.items.len() {
            self.items.remove(i);
        }
    }
}
