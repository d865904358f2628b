//! The messages as toasts over the studio's panels, in the lower right corner of the
//! central area: they never push the layout, news fades after a few seconds, a warning
//! later, an error stays until its ✖ is clicked.

use egui::RichText;

use super::shared::Outbox;
use crate::session::Command;
use crate::session::notices::{Level, Notices};

/// The widest a toast is drawn.
const TOAST_WIDTH: f32 = 460.0;

/// Draws the messages over `area` (the central panel's rect), newest at the bottom; a click
/// on a message's ✖ becomes [`Command::DismissNotice`].
pub fn notices_ui(notices: &Notices, area: egui::Rect, ctx: &egui::Context, out: &mut Outbox) {
    if notices.items().is_empty() {
        return;
    }
    if notices.fading() {
        // Drawn again while a message ages, so it fades and goes without input.
        ctx.request_repaint_after(std::time::Duration::from_millis(100));
    }
    let width = TOAST_WIDTH.min(area.width() - 16.0).max(120.0);
    egui::Area::new(egui::Id::unique("sous").with("notices"))
        .order(egui::Order::Foreground)
        .pivot(egui::Align2::RIGHT_BOTTOM)
        .fixed_pos(area.right_bottom() - egui::vec2(8.0, 8.0))
        .interactable(true)
        .show(ctx, |ui| {
            ui.set_max_width(width);
            for (i, n) in notices.items().iter().enumerate() {
                toast(ui, i, n, width, out);
                ui.add_space(4.0);
            }
        });
}

fn toast(
    ui: &mut egui::Ui,
    i: usize,
    n: &crate::session::notices::Notice,
    width: f32,
    out: &mut Outbox,
) {
    let (icon, color) = match n.level {
        Level::Info => ("ℹ", ui.visuals().hyperlink_color),
        Level::Warning => ("⚠", ui.visuals().warn_fg_color),
        Level::Error => ("⛔", ui.visuals().error_fg_color),
    };
    ui.scope(|ui| {
        ui.set_opacity(n.opacity());
        egui::Frame::new()
            .fill(ui.visuals().window_fill)
            .stroke(egui::Stroke::new(1.0, color))
            .corner_radius(6.0)
            .shadow(ui.visuals().popup_shadow)
            .inner_margin(egui::Margin::symmetric(10, 6))
            .show(ui, |ui| {
                ui.set_width(width - 20.0);
                ui.horizontal(|ui| {
                    ui.label(RichText::new(icon).color(color));
                    if ui.small_button("✖").on_hover_text("Dismiss").clicked() {
                        out.push(Command::DismissNotice(i));
                    }
                    ui.add(
                        egui::Label::new(RichText::new(&n.text).color(if n.level == Level::Info {
                            ui.visuals().text_color()
                        } else {
                            color
                        }))
                        .wrap(),
                    );
                });
            });
    });
}
