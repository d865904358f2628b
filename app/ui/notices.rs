//! The messages above the studio's panels, each with a button that dismisses it.

use egui::RichText;

use super::shared::Outbox;
use crate::session::Command;
use crate::session::notices::{Level, Notices};

/// Draws the messages; a click on a message's ✖ becomes [`Command::DismissNotice`].
pub fn notices_ui(notices: &Notices, ui: &mut egui::Ui, out: &mut Outbox) {
    for (i, n) in notices.items().iter().enumerate() {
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
                        egui::Label::new(RichText::new(&n.text).color(if n.level == Level::Info {
                            ui.visuals().text_color()
                        } else {
                            color
                        }))
                        .wrap(),
                    );
                    ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                        if ui.small_button("✖").on_hover_text("Dismiss").clicked() {
                            out.push(Command::DismissNotice(i));
                        }
                    });
                });
            });
    }
}
