//! The player: the lesson's video decoded for display (the clock and the sound are the
//! session's), and the video panel with its transport.

use std::path::{Path, PathBuf};
use std::time::Duration;

use egui::{Color32, ColorImage, RichText, TextureHandle, TextureOptions};

use super::shared::{Outbox, clock_text, name_combo};
use crate::media::frame_worker::FrameWorker;
use crate::media::{MediaError, Probe, probe};
use crate::session::clock::SPEEDS;
use crate::session::{Command, Session};

/// A video file open for display: its frames come from a decoding thread.
pub struct VideoSource {
    pub path: PathBuf,
    pub probe: Probe,
    worker: FrameWorker,
    texture: Option<TextureHandle>,
    /// The worker's frame count when the texture was uploaded.
    uploaded: u64,
    /// Frames shown so far (benchmarks: does decoding keep up with playing?).
    pub frames_shown: u64,
}

/// How long a screenshot or a test waits for the frame at the playhead.
const SETTLE: Duration = Duration::from_secs(10);

impl VideoSource {
    pub fn open(path: &Path) -> Result<Self, MediaError> {
        let probe = probe(path)?;
        let worker = FrameWorker::open(path)?;
        Ok(Self {
            path: path.to_path_buf(),
            probe,
            worker,
            texture: None,
            uploaded: 0,
            frames_shown: 0,
        })
    }

    /// Waits until the frame for `t` is there (screenshots, tests).
    pub fn settle(&mut self, t: f64) -> Result<(), MediaError> {
        self.worker.settle(t, SETTLE).map(|_| ())
    }

    /// The texture of the frame due at `t`, uploaded when the frame changed; None while the
    /// first frame is being decoded.
    pub fn texture(
        &mut self,
        ctx: &egui::Context,
        t: f64,
    ) -> Result<Option<&TextureHandle>, MediaError> {
        // `settle` may have taken frames since the last upload: the texture follows the
        // frame count, not only what this call took.
        self.worker.show(t)?;
        let taken = self.worker.frames_taken();
        let changed = taken != self.uploaded;
        let Some(frame) = self.worker.frame() else {
            ctx.request_repaint_after(Duration::from_millis(5));
            return Ok(None);
        };
        if changed {
            self.frames_shown += 1;
        }
        self.uploaded = taken;
        if changed || self.texture.is_none() {
            let img = &frame.image;
            let color = ColorImage::from_rgb([img.width() as usize, img.height() as usize], img);
            match &mut self.texture {
                Some(tex) => tex.set(color, TextureOptions::LINEAR),
                None => {
                    self.texture = Some(ctx.load_texture("video", color, TextureOptions::LINEAR))
                }
            }
        }
        if frame.time_secs + 1.0 < t {
            // Far behind (a seek in progress): look again soon.
            ctx.request_repaint_after(Duration::from_millis(5));
        }
        Ok(self.texture.as_ref())
    }
}

/// The video panel: the frame at the playhead with the subtitle over it, the transport and
/// the time slider.
pub fn player_ui(
    session: &Session,
    video: &mut Option<VideoSource>,
    show_subtitles: bool,
    ui: &mut egui::Ui,
    height: f32,
    out: &mut Outbox,
) {
    ui.strong("Video");
    let t = session.clock.position_secs();
    let width = ui.available_width();
    let view_h = (height - 90.0).max(80.0);
    let subtitle = session
        .doc
        .cues()
        .filter(|_| show_subtitles)
        .and_then(|s| s.text_at(t));
    let ctx = ui.ctx().clone();
    let shown = match video {
        Some(v) => {
            let (w, h) = (v.probe.width as f32, v.probe.height as f32);
            let scale = (width / w).min(view_h / h);
            let size = egui::vec2(w * scale, h * scale);
            match v.texture(&ctx, t) {
                Ok(Some(tex)) => {
                    let r = ui.add(egui::Image::new((tex.id(), size)));
                    Some(r.rect)
                }
                Ok(None) => {
                    let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
                    ui.painter()
                        .rect_filled(rect, 4.0, ui.visuals().extreme_bg_color);
                    Some(rect)
                }
                Err(e) => {
                    out.push(Command::VideoFailed(format!(
                        "cannot decode the video: {e}"
                    )));
                    *video = None;
                    None
                }
            }
        }
        None => None,
    };
    let rect = match shown {
        Some(r) => r,
        None => {
            let size = egui::vec2(width, (width * 9.0 / 16.0).min(view_h));
            let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
            ui.painter()
                .rect_filled(rect, 4.0, ui.visuals().extreme_bg_color);
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "No video in this lesson",
                egui::FontId::proportional(14.0),
                ui.visuals().weak_text_color(),
            );
            rect
        }
    };
    if let Some(text) = subtitle {
        let galley = ui.painter().layout(
            text,
            egui::FontId::proportional(16.0),
            Color32::WHITE,
            rect.width() - 24.0,
        );
        let pos = egui::pos2(
            rect.center().x - galley.size().x / 2.0,
            rect.bottom() - galley.size().y - 12.0,
        );
        ui.painter().rect_filled(
            egui::Rect::from_min_size(pos, galley.size()).expand(4.0),
            3.0,
            Color32::from_black_alpha(170),
        );
        ui.painter().galley(pos, galley, Color32::WHITE);
    }
    ui.horizontal(|ui| {
        let icon = if session.clock.playing { "⏸" } else { "▶" };
        if ui
            .button(icon)
            .on_hover_text("Play / pause (Space)")
            .clicked()
        {
            out.push(Command::TogglePlaying);
        }
        if ui
            .button("⏴")
            .on_hover_text("Previous frame (Left arrow)")
            .clicked()
        {
            out.push(Command::StepFrames(-1));
        }
        if ui
            .button("⏵")
            .on_hover_text("Next frame (Right arrow)")
            .clicked()
        {
            out.push(Command::StepFrames(1));
        }
        let mut speed = session.clock.speed;
        let combo = egui::ComboBox::from_id_salt("speed")
            .selected_text(format!("{speed}x"))
            .width(60.0)
            .show_ui(ui, |ui| {
                for s in SPEEDS {
                    ui.selectable_value(&mut speed, s, format!("{s}x"));
                }
            });
        name_combo(&combo.response, "video speed", &format!("{speed}x"));
        if speed != session.clock.speed {
            out.push(Command::SetSpeed(speed));
        }
        let mut pos = t;
        let dur = session.duration_secs();
        ui.spacing_mut().slider_width = (ui.available_width() - 110.0).max(40.0);
        if ui
            .add(
                egui::Slider::new(&mut pos, 0.0..=dur)
                    .show_value(false)
                    .text("video time"),
            )
            .changed()
        {
            out.push(Command::Seek(pos));
        }
    });
    ui.label(
        RichText::new(format!(
            "{}  ·  {}",
            clock_text(t),
            match &session.video {
                Some(v) => format!(
                    "{}x{} {:.3} fps {}",
                    v.probe.width, v.probe.height, v.probe.fps, v.probe.video_codec
                ),
                None => "no video".into(),
            }
        ))
        .weak(),
    );
}
