//! The preview column: the arm view with its transport, success lights, warnings and the
//! joint-angle plot.

use std::sync::Arc;

use egui::RichText;

use super::preview::{Scope, joint_plot_ui};
use super::studio::{Studio, clock_text};
use crate::render::CameraPreset;

pub fn preview_ui(studio: &mut Studio, ui: &mut egui::Ui, height: f32) {
    ui.horizontal(|ui| {
        ui.strong("Arm preview");
        ui.selectable_value(&mut studio.preview.scope, Scope::Segment, "segment");
        ui.selectable_value(&mut studio.preview.scope, Scope::Lesson, "lesson");
    });
    let Some(wb) = studio.workbench.as_ref().map(Arc::clone) else {
        ui.label(
            RichText::new(
                "No scene: the lesson names no workbench, so there is nothing to preview.",
            )
            .weak(),
        );
        return;
    };
    let width = ui.available_width();
    let view_h = (height * 0.55).clamp(120.0, width * 0.75);
    studio.preview.view_ui(ui, &wb, egui::vec2(width, view_h));
    let p = &mut studio.preview;
    let duration = p.duration_secs();
    ui.horizontal(|ui| {
        let icon = if p.playing { "⏸" } else { "▶" };
        if ui
            .add_enabled(p.plan.is_some(), egui::Button::new(icon))
            .on_hover_text("play / pause the preview")
            .clicked()
        {
            if !p.playing && p.time_secs >= duration {
                p.time_secs = 0.0;
            }
            p.playing = !p.playing;
        }
        let speed = egui::ComboBox::from_id_salt("preview speed")
            .selected_text(format!("{}x", p.speed))
            .width(56.0)
            .show_ui(ui, |ui| {
                for s in super::player::SPEEDS {
                    ui.selectable_value(&mut p.speed, s, format!("{s}x"));
                }
            });
        super::name_combo(&speed.response, "preview speed", &format!("{}x", p.speed));
        let camera = egui::ComboBox::from_id_salt("camera")
            .selected_text("camera")
            .width(70.0)
            .show_ui(ui, |ui| {
                for preset in CameraPreset::ALL {
                    if ui.button(preset.name()).clicked() {
                        p.camera = preset.camera(&wb.scene);
                    }
                }
            });
        super::name_combo(&camera.response, "camera", "camera");
        ui.spacing_mut().slider_width = (ui.available_width() - 140.0).max(40.0);
        let mut t = p.time_secs;
        if ui
            .add(
                egui::Slider::new(&mut t, 0.0..=duration.max(0.01))
                    .show_value(false)
                    .text("plan time"),
            )
            .changed()
        {
            p.time_secs = t;
            p.playing = false;
        }
        ui.label(clock_text(p.time_secs));
    });
    // Per-step lights.
    if p.simulating {
        ui.horizontal(|ui| {
            ui.spinner();
            ui.label(if p.plan.is_some() {
                "simulating…"
            } else {
                "planning…"
            });
        });
    }
    if let Some(e) = &p.plan_error {
        ui.colored_label(ui.visuals().error_fg_color, format!("not planned: {e}"));
    }
    if let Some(f) = &p.start_failure {
        ui.colored_label(
            ui.visuals().warn_fg_color,
            format!(
                "segment {} failed ({}): this segment starts from the state before it",
                f.segment + 1,
                f.reason
            ),
        );
    }
    let lights = p.lights();
    if !lights.is_empty() {
        ui.horizontal_wrapped(|ui| {
            for (step, light, reason) in &lights {
                let (dot, _) = ui.allocate_exact_size(egui::vec2(10.0, 10.0), egui::Sense::hover());
                ui.painter().circle_filled(dot.center(), 4.5, light.color());
                let r = ui.label(RichText::new(step).color(light.color()));
                if let Some(reason) = reason {
                    r.on_hover_text(reason);
                }
            }
        });
    }
    if let Some(report) = &p.sim {
        let (text, color) = if report.success {
            (
                "task succeeded in simulation",
                super::preview::Light::Ok.color(),
            )
        } else {
            (
                "task failed in simulation",
                super::preview::Light::Failed.color(),
            )
        };
        ui.label(RichText::new(text).color(color).strong());
        for g in report.goals.iter().filter(|g| !g.success) {
            ui.label(
                RichText::new(format!(
                    "goal {}: {}",
                    g.goal,
                    g.reason.as_deref().unwrap_or("not met")
                ))
                .small(),
            );
        }
    }
    if let Some(plan) = &p.plan {
        for w in &plan.warnings {
            ui.colored_label(ui.visuals().warn_fg_color, format!("⚠ {w}"));
        }
        let plot_h = ui.available_height().clamp(60.0, 220.0);
        joint_plot_ui(ui, plan, p.time_secs, plot_h);
    }
}
