//! The arm preview: the rehearsal of the selected segment (or the whole lesson) drawn by
//! the kitchen renderer, with the end effector's trail, its transport, per-step success
//! lights, the planner's warnings and a joint-angle plot. Planning and simulating are the
//! session's ([`crate::session::rehearsal`]); this file only draws them.

use std::sync::Arc;

use egui::{
    Color32, ColorImage, Pos2, Rect, RichText, Stroke, TextureHandle, TextureOptions, Vec2,
};

use super::shared::{Outbox, clock_text, name_combo};
use crate::motion::planner::Plan;
use crate::motion::workbench::Workbench;
use crate::render::{Camera, CameraPreset, Renderer, RobotVisuals, frame_for};
use crate::scene::Scene;
use crate::session::clock::SPEEDS;
use crate::session::rehearsal::{Light, Rehearsal, Scope};
use crate::session::{Command, Session};
use crate::sim::{SimOptions, replay};

/// The preview's drawing state: the renderer, the camera, the texture egui shows.
pub struct PreviewView {
    pub camera: Camera,
    renderer: Option<Result<Renderer, String>>,
    /// egui's wgpu device: when given, the kitchen is drawn on it into a texture egui samples
    /// directly; otherwise on a device of its own and read back.
    gpu: Option<egui_wgpu::RenderState>,
    native: Option<egui::TextureId>,
    /// Why the preview cannot draw, once, for the studio's messages.
    pub renderer_error: Option<String>,
    /// Why the last frame could not be drawn.
    draw_error: Option<String>,
    texture: Option<TextureHandle>,
    rendered: Option<(f64, [u64; 5], [u32; 2], u64)>,
    /// The robot's meshes and colours, for the workbench they were made for.
    visuals: Option<(Arc<Workbench>, Arc<RobotVisuals>)>,
}

impl PreviewView {
    pub fn new(workbench: Option<&Workbench>, gpu: Option<egui_wgpu::RenderState>) -> Self {
        let camera = workbench
            .map(|w| CameraPreset::Front.camera(&w.scene))
            .unwrap_or(Camera {
                yaw_deg: 0.0,
                pitch_deg: 25.0,
                distance_m: 2.0,
                target: [0.0; 3],
                fov_y_deg: 45.0,
            });
        Self {
            camera,
            renderer: None,
            gpu,
            native: None,
            renderer_error: None,
            draw_error: None,
            texture: None,
            rendered: None,
            visuals: None,
        }
    }

    fn visuals_of(&mut self, workbench: &Arc<Workbench>) -> Arc<RobotVisuals> {
        match &self.visuals {
            Some((w, v)) if Arc::ptr_eq(w, workbench) => Arc::clone(v),
            _ => {
                let v = Arc::new(RobotVisuals::new(&workbench.robot));
                self.visuals = Some((Arc::clone(workbench), Arc::clone(&v)));
                v
            }
        }
    }

    /// Draws the kitchen at the preview's time into `rect` (re-rendered only on change).
    pub fn view_ui(
        &mut self,
        ui: &mut egui::Ui,
        rehearsal: &Rehearsal,
        workbench: &Arc<Workbench>,
        size: Vec2,
    ) {
        let (rect, response) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
        // Orbit with the left button, zoom with the wheel.
        if response.dragged() {
            let d = response.drag_delta();
            self.camera.yaw_deg -= f64::from(d.x) * 0.4;
            self.camera.pitch_deg =
                (self.camera.pitch_deg + f64::from(d.y) * 0.3).clamp(-5.0, 89.0);
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.distance_m =
                    (self.camera.distance_m * (1.0 - f64::from(scroll) * 0.002)).clamp(0.3, 8.0);
            }
        }
        let ppp = ui.ctx().pixels_per_point();
        let px = [
            ((rect.width() * ppp).round() as u32).clamp(16, 1920),
            ((rect.height() * ppp).round() as u32).clamp(16, 1080),
        ];
        if self.renderer.is_none() {
            let made = match &self.gpu {
                Some(rs) => {
                    Renderer::for_textures(rs.device.clone(), rs.queue.clone(), &rs.adapter)
                        .or_else(|e| {
                            tracing::warn!("the preview draws on a device of its own: {e}");
                            self.gpu = None;
                            Renderer::new_headless()
                        })
                }
                None => Renderer::new_headless(),
            };
            if let Err(e) = &made {
                self.renderer_error = Some(format!("no arm preview: {e}"));
            }
            self.renderer = Some(made.map_err(|e| e.to_string()));
        }
        let gpu = self.gpu.clone();
        let visuals = self.visuals_of(workbench);
        let Some(renderer) = self.renderer.as_mut() else {
            return;
        };
        let renderer = match renderer {
            Ok(r) => r,
            Err(e) => {
                ui.painter()
                    .rect_filled(rect, 4.0, ui.visuals().extreme_bg_color);
                ui.painter().text(
                    rect.center(),
                    egui::Align2::CENTER_CENTER,
                    format!("No 3D preview: {e}"),
                    egui::FontId::proportional(13.0),
                    ui.visuals().error_fg_color,
                );
                return;
            }
        };
        let cam_key = [
            self.camera.yaw_deg.to_bits(),
            self.camera.pitch_deg.to_bits(),
            self.camera.distance_m.to_bits(),
            self.camera.target[0].to_bits(),
            self.camera.target[2].to_bits(),
        ];
        let key = (rehearsal.time_secs, cam_key, px, rehearsal.generation);
        if self.rendered != Some(key) || (self.texture.is_none() && self.native.is_none()) {
            let scene: &Scene = rehearsal.start.as_deref().unwrap_or(&workbench.scene);
            let state = match &rehearsal.plan {
                Some(plan) => replay::state_at(
                    scene,
                    &workbench.robot,
                    plan,
                    rehearsal.time_secs,
                    SimOptions::default().seed,
                ),
                None => {
                    crate::render::initial_state(scene, &workbench.robot).map_err(|e| e.to_string())
                }
            };
            let frame = state
                .map(|state| frame_for(scene, &workbench.robot, &visuals, &state, self.camera).0);
            let drawn = match (&gpu, frame) {
                (_, Err(e)) => Err(e),
                (Some(rs), Ok(frame)) => renderer
                    .render_to_texture(&frame, px[0], px[1])
                    .map_err(|e| e.to_string())
                    .map(|view| {
                        let mut egui_renderer = rs.renderer.write();
                        match self.native {
                            Some(id) => egui_renderer.update_egui_texture_from_wgpu_texture(
                                &rs.device,
                                &view,
                                egui_wgpu::wgpu::FilterMode::Linear,
                                id,
                            ),
                            None => {
                                self.native = Some(egui_renderer.register_native_texture(
                                    &rs.device,
                                    &view,
                                    egui_wgpu::wgpu::FilterMode::Linear,
                                ))
                            }
                        }
                    }),
                (None, Ok(frame)) => renderer
                    .render_rgba(&frame, px[0], px[1])
                    .map_err(|e| e.to_string())
                    .map(|image| {
                        let color = ColorImage::from_rgba_unmultiplied(
                            [image.width() as usize, image.height() as usize],
                            image.as_raw(),
                        );
                        match &mut self.texture {
                            Some(t) => t.set(color, TextureOptions::LINEAR),
                            None => {
                                self.texture = Some(ui.ctx().load_texture(
                                    "preview",
                                    color,
                                    TextureOptions::LINEAR,
                                ))
                            }
                        }
                    }),
            };
            match drawn {
                Ok(()) => {
                    self.rendered = Some(key);
                    self.draw_error = None;
                }
                Err(e) => self.draw_error = Some(e),
            }
        }
        let shown = self
            .native
            .or_else(|| self.texture.as_ref().map(TextureHandle::id));
        if let Some(id) = shown {
            ui.painter().image(
                id,
                rect,
                Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
                Color32::WHITE,
            );
        }
        self.trail_ui(ui, rehearsal, rect, px);
    }
    /// The end effector's path: the part travelled bright, the rest faint.
    fn trail_ui(&self, ui: &egui::Ui, rehearsal: &Rehearsal, rect: Rect, px: [u32; 2]) {
        let to_screen = |p: [f64; 3]| {
            self.camera.project(p, px[0], px[1]).map(|[x, y]| {
                rect.min
                    + Vec2::new(
                        x / px[0] as f32 * rect.width(),
                        y / px[1] as f32 * rect.height(),
                    )
            })
        };
        let (done, todo): (Vec<_>, Vec<_>) = rehearsal
            .trail
            .iter()
            .partition(|(t, _)| *t <= rehearsal.time_secs);
        let line = |points: Vec<&(f64, [f64; 3])>, stroke: Stroke| {
            let pts: Vec<Pos2> = points.iter().filter_map(|(_, p)| to_screen(*p)).collect();
            if pts.len() > 1 {
                ui.painter()
                    .with_clip_rect(rect)
                    .add(egui::Shape::line(pts, stroke));
            }
        };
        line(
            todo,
            Stroke::new(1.0, Color32::from_rgba_unmultiplied(255, 200, 60, 90)),
        );
        line(
            done,
            Stroke::new(2.0, Color32::from_rgba_unmultiplied(255, 170, 0, 230)),
        );
    }
}

impl Drop for PreviewView {
    fn drop(&mut self) {
        if let (Some(rs), Some(id)) = (&self.gpu, self.native) {
            rs.renderer.write().free_texture(&id);
        }
    }
}

/// The colour of a step's light.
pub fn light_color(light: Light) -> Color32 {
    match light {
        Light::Ok => Color32::from_rgb(60, 180, 75),
        Light::Failed => Color32::from_rgb(220, 60, 50),
        Light::Pending => Color32::from_gray(140),
    }
}

/// The preview column: the arm view with its transport, success lights, warnings and the
/// joint-angle plot.
pub fn preview_ui(
    session: &Session,
    view: &mut PreviewView,
    ui: &mut egui::Ui,
    height: f32,
    out: &mut Outbox,
) {
    let p = &session.rehearsal;
    ui.horizontal(|ui| {
        ui.strong("Arm preview");
        for (scope, name) in [(Scope::Segment, "segment"), (Scope::Lesson, "lesson")] {
            if ui.selectable_label(p.scope == scope, name).clicked() && p.scope != scope {
                out.push(Command::SetScope(scope));
            }
        }
    });
    let Some(wb) = session.workbench.as_ref() else {
        ui.label(
            RichText::new(
                "No scene: the lesson names no workbench, so there is nothing to preview. Choose one in the Scene menu.",
            )
            .weak(),
        );
        return;
    };
    let width = ui.available_width();
    let view_h = (height * 0.55).clamp(120.0, width * 0.75);
    view.view_ui(ui, p, wb, egui::vec2(width, view_h));
    let duration = p.duration_secs();
    ui.horizontal(|ui| {
        let icon = if p.playing { "⏸" } else { "▶" };
        if ui
            .add_enabled(p.plan.is_some(), egui::Button::new(icon))
            .on_hover_text("play / pause the preview")
            .clicked()
        {
            out.push(Command::TogglePreviewPlaying);
        }
        let mut speed = p.speed;
        let combo = egui::ComboBox::from_id_salt("preview speed")
            .selected_text(format!("{}x", p.speed))
            .width(56.0)
            .show_ui(ui, |ui| {
                for s in SPEEDS {
                    ui.selectable_value(&mut speed, s, format!("{s}x"));
                }
            });
        name_combo(&combo.response, "preview speed", &format!("{}x", p.speed));
        if speed != p.speed {
            out.push(Command::PreviewSpeed(speed));
        }
        let camera = egui::ComboBox::from_id_salt("camera")
            .selected_text("camera")
            .width(70.0)
            .show_ui(ui, |ui| {
                for preset in CameraPreset::ALL {
                    if ui.button(preset.name()).clicked() {
                        view.camera = preset.camera(&wb.scene);
                    }
                }
            });
        name_combo(&camera.response, "camera", "camera");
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
            out.push(Command::PreviewSeek(t));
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
    if let Some(e) = p.plan_error.as_ref().or(view.draw_error.as_ref()) {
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
                ui.painter()
                    .circle_filled(dot.center(), 4.5, light_color(*light));
                let r = ui.label(RichText::new(step).color(light_color(*light)));
                if let Some(reason) = reason {
                    r.on_hover_text(reason);
                }
            }
        });
    }
    if let Some(report) = &p.sim {
        // What the verdict is of: the selected segment, or the whole lesson's task.
        let what = match (p.scope, session.selected) {
            (Scope::Segment, Some(i)) => format!(
                "segment {} of {}",
                i + 1,
                session.doc.lesson().segments.len()
            ),
            (Scope::Segment, None) => "the segment".to_string(),
            (Scope::Lesson, _) => "the task".to_string(),
        };
        let (text, color) = if report.success {
            (
                format!("{what} succeeds in simulation"),
                light_color(Light::Ok),
            )
        } else {
            (
                format!("{what} fails in simulation"),
                light_color(Light::Failed),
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

/// The joint-angle plot of a plan with the preview's time marked.
pub fn joint_plot_ui(ui: &mut egui::Ui, plan: &Plan, time_secs: f64, height: f32) {
    use egui_plot::{Legend, Line, Plot, PlotPoints, VLine};
    Plot::new("joint angles")
        .height(height)
        .legend(Legend::default())
        .x_axis_label("s")
        .y_axis_label("rad")
        .allow_scroll(false)
        .show(ui, |plot| {
            for (j, name) in plan.joints.iter().enumerate() {
                let points: PlotPoints<'_> = plan
                    .trajectory
                    .iter()
                    .map(|s| [s.t, s.q.get(j).copied().unwrap_or(0.0)])
                    .collect();
                plot.line(Line::new(name.clone(), points));
            }
            plot.vline(VLine::new("now", time_secs));
        });
}
