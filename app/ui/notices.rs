//! Dismissible messages: what went wrong (or right) in words, never a panic.

use egui::RichText;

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

    /// The messages, each with a button that dismisses it.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let mut dismiss = None;
        for (i, n) in self.items.iter().enumerate() {
            let (icon, color) = match n.level {
                Level::Info => ("ℹ", ui.visuals().hyperlink_color),
                Level::Warning => ("⚠", ui.visuals().warn_fg_color),
                Level::Error => ("⛔", ui.visuals().error_fg_color),
            };
            egui::Frame::new()
                .fill(ui.visuals().faint_bg_color)
                .stroke(egui::Stroke::new(1.0, color))
                .corner_radius(4.0)
                .inner_margin(egui::Margin::symmetric(8, 4))
                .show(ui, |ui| {
                    ui.horizontal(|ui| {
                        ui.label(RichText::new(icon).color(color));
                        ui.add(
                            egui::Label::new(RichText::new(&n.text).color(
                                if n.level == Level::Info {
                                    ui.visuals().text_color()
                                } else {
                                    color
                                },
                            ))
                            .wrap(),
                        );
                        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                            if ui.small_button("✖").on_hover_text("Dismiss").clicked() {
                                dismiss = Some(i);
                            }
                        });
                    });
                });
        }
        if let Some(i) = dismiss {
            self.items.remove(i);
        }
    }
}
