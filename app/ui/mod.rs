//! The studio, the desktop app (egui + eframe): play a lesson's video, correct its steps
//! segment by segment, preview them on the simulated arm and export the result.
//!
//! Everything a frame shows lives in [`Studio`]; [`StudioApp`] puts it in an eframe window and
//! [`headless::HeadlessRenderer`] draws it offscreen.

pub mod document;
pub mod finetune;
pub mod generate;
pub mod headless;
pub mod notices;
pub mod player;
pub mod preview;
mod preview_panel;
pub mod recent;
mod steps_editor;
pub mod studio;
pub mod teacher;
mod timeline;
pub mod transcribe;

use std::time::Instant;

/// Gives a combo box an accessible name (screen readers, UI tests) beside its shown value.
pub(crate) fn name_combo(response: &egui::Response, name: &str, value: &str) {
    response.widget_info(|| {
        let mut info = egui::WidgetInfo::new(egui::Role::ComboBox);
        info.label = Some(name.to_string());
        info.current_text_value = Some(value.to_string());
        info
    });
}

pub use studio::{Pick, Picker, SHORTCUTS, Studio, StudioOptions, clock_text};

/// Frame-time percentiles of a run of the studio (`sous studio --bench-frames N`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct FrameStats {
    pub frames: usize,
    pub startup_to_first_frame_ms: f64,
    pub p50_ms: f64,
    pub p90_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    pub fps_mean: f64,
    pub adapter: String,
    /// The studio's messages when the run ended.
    pub messages: Vec<String>,
}

/// Percentiles of frame times (seconds) in milliseconds.
pub fn frame_stats(frame_secs: &[f64], startup_ms: f64, adapter: String) -> FrameStats {
    let mut v: Vec<f64> = frame_secs.iter().map(|s| s * 1e3).collect();
    v.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        if v.is_empty() {
            0.0
        } else {
            v[((v.len() - 1) as f64 * q).round() as usize]
        }
    };
    let total: f64 = v.iter().sum();
    FrameStats {
        frames: v.len(),
        startup_to_first_frame_ms: startup_ms,
        p50_ms: pick(0.5),
        p90_ms: pick(0.9),
        p99_ms: pick(0.99),
        max_ms: pick(1.0),
        fps_mean: if total > 0.0 {
            v.len() as f64 * 1e3 / total
        } else {
            0.0
        },
        adapter,
        messages: Vec::new(),
    }
}

/// Measures frame times for `frames` frames while the video plays, then closes the window.
struct Bench {
    frames: usize,
    started: Instant,
    first_frame_ms: Option<f64>,
    out: std::sync::Arc<std::sync::Mutex<Option<FrameStats>>>,
}

/// The studio in an eframe window.
pub struct StudioApp {
    pub studio: Studio,
    bench: Option<Bench>,
    adapter: String,
}

impl StudioApp {
    pub fn new(cc: &eframe::CreationContext<'_>, mut studio: Studio) -> Self {
        studio.set_gpu(cc.wgpu_render_state.clone());
        let adapter = cc
            .wgpu_render_state
            .as_ref()
            .map(|s| {
                let i = s.adapter.get_info();
                format!("{} ({:?})", i.name, i.backend)
            })
            .unwrap_or_else(|| "OpenGL (glow)".into());
        Self {
            studio,
            bench: None,
            adapter,
        }
    }
}

impl eframe::App for StudioApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        if let Some(b) = &mut self.bench
            && b.first_frame_ms.is_none()
        {
            b.first_frame_ms = Some(b.started.elapsed().as_secs_f64() * 1e3);
            // The benchmark plays the video with the preview open, from the start.
            self.studio.frame_secs.clear();
            self.studio.clock.seek(0.0);
            self.studio.clock.set_playing(true);
            self.studio.preview.playing = true;
        }
        self.studio.ui(ui);
        if let Some(b) = &self.bench {
            ui.ctx().request_repaint();
            if self.studio.frame_secs.len() >= b.frames {
                if let Ok(mut out) = b.out.lock() {
                    let mut stats = frame_stats(
                        &self.studio.frame_secs,
                        b.first_frame_ms.unwrap_or(0.0),
                        self.adapter.clone(),
                    );
                    stats.messages = self.studio.notices.texts();
                    *out = Some(stats);
                }
                ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        // Nothing is lost on closing: a take being recorded becomes the narration, and
        // unsaved edits stay in the autosave.
        self.studio.stop_recording();
        self.studio.autosave_now();
    }
}

/// Opens the studio window and runs it until it is closed. With `bench_frames`, plays the
/// video for that many frames, closes, and returns the frame times.
pub fn run_window(
    studio_options: StudioOptions,
    bench_frames: Option<usize>,
    started: Instant,
) -> Result<Option<FrameStats>, String> {
    let title = format!("sous studio: {}", studio_options.lesson.display());
    // wgpu when it finds an adapter; otherwise OpenGL, so that the studio still opens (the
    // arm preview then says why it cannot draw).
    let renderer = if wgpu_adapter_available() {
        eframe::Renderer::Wgpu
    } else {
        tracing::warn!("no wgpu adapter: the studio draws with OpenGL");
        eframe::Renderer::Glow
    };
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title(title)
            .with_app_id("sous")
            .with_inner_size([1440.0, 900.0])
            .with_min_inner_size([900.0, 600.0]),
        renderer,
        // Frame times are measured without waiting for the display's refresh.
        wgpu_options: egui_wgpu::WgpuConfiguration {
            surface: egui_wgpu::SurfaceConfig {
                present_mode: if bench_frames.is_some() {
                    egui_wgpu::wgpu::PresentMode::AutoNoVsync
                } else {
                    egui_wgpu::wgpu::PresentMode::AutoVsync
                },
                ..egui_wgpu::SurfaceConfig::LOW_LATENCY
            },
            ..Default::default()
        },
        ..Default::default()
    };
    let out = std::sync::Arc::new(std::sync::Mutex::new(None));
    let result = out.clone();
    eframe::run_native(
        "sous",
        options,
        Box::new(move |cc| {
            let studio = Studio::new(studio_options);
            let mut app = StudioApp::new(cc, studio);
            app.bench = bench_frames.map(|frames| Bench {
                frames,
                started,
                first_frame_ms: None,
                out,
            });
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| {
        format!(
            "the studio window could not be opened: {e}. It draws with wgpu: a GPU driver, or Mesa's \
software Vulkan (Debian: mesa-vulkan-drivers) on machines without one"
        )
    })?;
    Ok(result.lock().ok().and_then(|g| g.clone()))
}

/// Whether wgpu finds any adapter on the backends it would use for a window.
fn wgpu_adapter_available() -> bool {
    let backends =
        egui_wgpu::wgpu::Backends::from_env().unwrap_or(egui_wgpu::wgpu::Backends::all());
    let mut desc = egui_wgpu::wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    let instance = egui_wgpu::wgpu::Instance::new(desc);
    !pollster::block_on(instance.enumerate_adapters(backends)).is_empty()
}

#[cfg(test)]
mod tests {
    #[test]
    fn frame_stats_are_percentiles_in_ms() {
        let secs: Vec<f64> = (1..=100).map(|i| f64::from(i) / 1000.0).collect();
        let s = super::frame_stats(&secs, 12.0, "x".into());
        assert_eq!(s.frames, 100);
        assert_eq!(s.p50_ms, 51.0);
        assert_eq!(s.max_ms, 100.0);
        assert!((s.p99_ms - 99.0).abs() < 1e-9);
    }
}
