//! The window of Scene > "Locate objects from a photo": the photo with the tags found in it
//! drawn over it (the table's, the objects', and tags the scene does not know), and what
//! moved where.

use egui::{Color32, RichText, Stroke};

use super::shared::Outbox;
use crate::session::locate::LocatedPhoto;
use crate::session::{Command, Session};

/// The photo's texture, made once per located photo.
#[derive(Default)]
pub struct LocateView {
    texture: Option<(u64, egui::TextureHandle)>,
}

const TABLE: Color32 = Color32::from_rgb(60, 140, 255);
const OBJECT: Color32 = Color32::from_rgb(40, 200, 90);
const UNKNOWN: Color32 = Color32::from_rgb(255, 150, 30);

/// The window, when a photo has been located.
pub fn locate_ui(session: &Session, view: &mut LocateView, ctx: &egui::Context, out: &mut Outbox) {
    let Some(found) = session.located.as_deref() else {
        view.texture = None;
        return;
    };
    let texture = match &view.texture {
        Some((g, t)) if *g == found.generation => t.clone(),
        _ => {
            let img = &found.image;
            let color = egui::ColorImage::from_rgba_unmultiplied(
                [img.width() as usize, img.height() as usize],
                img.as_raw(),
            );
            let t = ctx.load_texture("located photo", color, egui::TextureOptions::LINEAR);
            view.texture = Some((found.generation, t.clone()));
            t
        }
    };
    let name = found
        .photo
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let mut open = true;
    egui::Window::new(format!("Objects located from {name}"))
        .id(egui::Id::unique("sous").with("located photo"))
        .open(&mut open)
        .collapsible(false)
        .default_width(660.0)
        .show(ctx, |ui| {
            photo_and_report(session, found, &texture, ui, out)
        });
    if !open {
        out.push(Command::CloseLocated);
    }
}

fn photo_and_report(
    session: &Session,
    found: &LocatedPhoto,
    texture: &egui::TextureHandle,
    ui: &mut egui::Ui,
    out: &mut Outbox,
) {
    let [w, h] = texture.size().map(|x| x as f32);
    let width = ui.available_width().clamp(320.0, 640.0);
    let scale = width / w;
    let (rect, _) = ui.allocate_exact_size(egui::vec2(width, h * scale), egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.image(
        texture.id(),
        rect,
        egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
        Color32::WHITE,
    );
    let scene = session.workbench.as_ref().map(|w| &w.scene);
    let at = |p: [f64; 2]| rect.min + egui::vec2(p[0] as f32 * scale, p[1] as f32 * scale);
    for d in &found.report.detections {
        let owner = scene.and_then(|s| s.tag_owner(d.family, d.id));
        let (colour, label) = match owner {
            Some(None) => (TABLE, format!("table {}", d.id)),
            Some(Some(i)) => (
                OBJECT,
                scene.map_or(String::new(), |s| s.objects[i].name().to_string()),
            ),
            None => (UNKNOWN, format!("{} {}?", d.family, d.id)),
        };
        let corners: Vec<egui::Pos2> = d.corners.iter().map(|c| at(*c)).collect();
        painter.add(egui::Shape::closed_line(corners, Stroke::new(2.0, colour)));
        painter.text(
            at(d.center) + egui::vec2(0.0, -10.0 - 12.0 * scale.min(1.0)),
            egui::Align2::CENTER_BOTTOM,
            label,
            egui::FontId::proportional(12.0),
            colour,
        );
    }
    ui.horizontal(|ui| {
        for (colour, what) in [
            (TABLE, "table tags"),
            (OBJECT, "objects"),
            (UNKNOWN, "not in the scene"),
        ] {
            ui.label(RichText::new("■").color(colour));
            ui.label(what);
        }
    });
    ui.separator();
    egui::Grid::new("located objects")
        .striped(true)
        .show(ui, |ui| {
            ui.strong("object");
            ui.strong("moved");
            ui.strong("to (x, y)");
            ui.strong("heading");
            ui.end_row();
            for o in &found.report.objects {
                ui.label(&o.name);
                ui.label(format!("{:.1} cm", 100.0 * o.moved_m));
                ui.label(format!("({:.3}, {:.3}) m", o.after.xyz[0], o.after.xyz[1]));
                ui.label(format!("{:.1}°", o.after.rpy[2].to_degrees()));
                ui.end_row();
            }
        });
    if !found.report.not_seen.is_empty() {
        ui.label(
            RichText::new(format!(
                "Not seen, left where they were: {}",
                found.report.not_seen.join(", ")
            ))
            .color(ui.visuals().warn_fg_color),
        );
    }
    for w in &found.report.warnings {
        ui.label(RichText::new(w).color(ui.visuals().warn_fg_color));
    }
    ui.label(
        RichText::new(format!(
            "The lesson's scene is now {}, beside it (Edit > Undo goes back).",
            found
                .scene
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
        ))
        .weak(),
    );
    if ui.button("Close").clicked() {
        out.push(Command::CloseLocated);
    }
}
