//! The studio, the desktop app (egui + eframe): play a lesson's video, correct its steps
//! segment by segment, preview them on the simulated arm and export the result.
//!
//! The state and logic live in [`crate::session::Session`]; [`Studio`] draws a session and
//! turns what a person does into commands, [`StudioApp`] puts it in an eframe window and
//! [`headless::HeadlessRenderer`] draws it offscreen. Each panel is a function of the
//! session (read only) and its own widget state that pushes commands into an
//! [`shared::Outbox`]; no panel uses another.

pub mod finetune;
pub mod headless;
pub mod locate;
pub mod long_bench;
pub mod menu;
pub mod notices;
pub mod player;
pub mod preview;
pub mod shared;
pub mod status;
pub mod steps_editor;
pub mod studio;
pub mod teacher;
pub mod timeline;

use std::path::PathBuf;
use std::time::Instant;

pub use crate::session::StudioOptions;
pub use shared::{Pick, Picked, Picker, clock_text};
pub use status::SHORTCUTS;
pub use studio::{Closing, Studio};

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
    /// Seconds of the preview played (at 1x) per second of wall-clock time while it played:
    /// 1 at real time.
    pub preview_real_time: f64,
    pub adapter: String,
    /// The studio's messages when the run ended.
    pub messages: Vec<String>,
}

/// Times in seconds as milliseconds, sorted.
pub(crate) fn sorted_ms(secs: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = secs.iter().map(|s| s * 1e3).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// The `q` quantile (0 to 1) of sorted values, the nearest rank; 0 when there are none.
pub(crate) fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        0.0
    } else {
        sorted[((sorted.len() - 1) as f64 * q).round() as usize]
    }
}

/// Percentiles of frame times (seconds) in milliseconds.
pub fn frame_stats(frame_secs: &[f64], startup_ms: f64, adapter: String) -> FrameStats {
    let v = sorted_ms(frame_secs);
    let pick = |q: f64| quantile(&v, q);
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
        preview_real_time: 0.0,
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

/// Saves the window's own pixels once the lesson is drawn and its background work is done,
/// then closes the window.
struct Capture {
    path: PathBuf,
    frames: usize,
    requested: bool,
    shot: std::sync::Arc<std::sync::Mutex<Option<std::sync::Arc<egui::ColorImage>>>>,
    out: std::sync::Arc<std::sync::Mutex<Option<Result<CaptureReport, String>>>>,
}

/// What `--capture` wrote.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CaptureReport {
    pub out: PathBuf,
    pub width: u32,
    pub height: u32,
    pub adapter: String,
    pub messages: Vec<String>,
}

/// The studio in an eframe window.
pub struct StudioApp {
    pub studio: Studio,
    bench: Option<Bench>,
    capture: Option<Capture>,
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
            capture: None,
            adapter,
        }
    }
}

impl StudioApp {
    /// `--capture`: the first frames start the background work, which is then waited for;
    /// a few frames later the window's pixels are asked for, saved, and the window closes.
    fn capture_frame(&mut self, ctx: &egui::Context) {
        let Some(c) = &mut self.capture else { return };
        c.frames += 1;
        ctx.request_repaint();
        if c.frames == 3 {
            self.studio.wait_background();
            return;
        }
        let shot = c.shot.lock().ok().and_then(|mut s| s.take());
        if let Some(image) = shot {
            let [w, h] = image.size;
            let bytes: Vec<u8> = image.pixels.iter().flat_map(|p| p.to_array()).collect();
            let result = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
                .ok_or_else(|| "the window's pixels did not fill its size".to_string())
                .and_then(|img| {
                    crate::fsutil::write_png(&c.path, &img).map_err(|e| e.to_string())?;
                    Ok(CaptureReport {
                        out: c.path.clone(),
                        width: img.width(),
                        height: img.height(),
                        adapter: self.adapter.clone(),
                        messages: self.studio.session.notices.texts(),
                    })
                });
            if let Ok(mut out) = c.out.lock() {
                *out = Some(result);
            }
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        } else if c.frames >= 8 && !c.requested {
            c.requested = true;
            let to = c.shot.clone();
            let again = ctx.clone();
            ctx.request_screenshot(move |image| {
                if let Ok(mut s) = to.lock() {
                    *s = Some(image);
                }
                again.request_repaint();
            });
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
            self.studio.preview_clock = (0.0, 0.0);
            self.studio.session.clock.seek(0.0);
            self.studio.session.clock.set_playing(true);
        }
        if self.bench.is_some() {
            // The preview plays whenever it has a plan, from the start again at its end.
            let r = &mut self.studio.session.rehearsal;
            if !r.playing && r.duration_secs() > 0.0 {
                r.time_secs = 0.0;
                r.playing = true;
            }
        }
        self.studio.ui(ui);
        self.capture_frame(ui.ctx());
        if let Some(b) = &self.bench {
            ui.ctx().request_repaint();
            if self.studio.frame_secs.len() >= b.frames {
                if let Ok(mut out) = b.out.lock() {
                    let mut stats = frame_stats(
                        &self.studio.frame_secs,
                        b.first_frame_ms.unwrap_or(0.0),
                        self.adapter.clone(),
                    );
                    stats.messages = self.studio.session.notices.texts();
                    let (played, wall) = self.studio.preview_clock;
                    stats.preview_real_time = if wall > 0.0 { played / wall } else { 0.0 };
                    *out = Some(stats);
                }
                ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        tracing::info!("the window is closing");
        let closing = Instant::now();
        if let Some(c) = &self.capture
            && let Ok(mut out) = c.out.lock()
            && out.is_none()
        {
            *out = Some(Err("the window closed before it was captured".into()));
        }
        // Nothing is lost on closing: a take being recorded becomes the narration, and
        // unsaved edits stay in the autosave.
        self.studio.session.stop_recording();
        if self.studio.closing != Closing::Discarded {
            self.studio.session.autosave_now();
        }
        tracing::info!(
            "saved what needed saving in {:.0} ms",
            closing.elapsed().as_secs_f64() * 1e3
        );
    }
}

/// What the window measured or captured before it closed.
#[derive(Debug, Clone, Default)]
pub struct WindowOutcome {
    pub frames: Option<FrameStats>,
    pub capture: Option<CaptureReport>,
}

/// Opens the studio window and runs it until it is closed. With `bench_frames`, plays the
/// video for that many frames, closes, and returns the frame times. With `capture`, saves
/// the window's pixels there once the lesson is drawn, and closes.
pub fn run_window(
    studio_options: StudioOptions,
    bench_frames: Option<usize>,
    capture: Option<PathBuf>,
    started: Instant,
) -> Result<WindowOutcome, String> {
    let title = format!("sous studio: {}", studio_options.lesson.display());
    // wgpu when it finds an adapter; otherwise OpenGL, so that the studio still opens (the
    // arm preview then says why it cannot draw).
    let renderer = if wgpu_adapter_available() {
        eframe::Renderer::Wgpu
    } else {
        tracing::warn!("no wgpu adapter: the studio draws with OpenGL");
        eframe::Renderer::Glow
    };
    let mut viewport = egui::ViewportBuilder::default();
    if let Some(icon) = crate::desktop::window_icon() {
        viewport = viewport.with_icon(std::sync::Arc::new(icon));
    }
    // The window's size and place and the panels' sizes are remembered beside the settings.
    let persistence_path = studio_options
        .settings_file
        .as_ref()
        .and_then(|f| f.parent())
        .map(|d| d.join("window.ron"));
    let options = eframe::NativeOptions {
        persist_window: persistence_path.is_some(),
        persistence_path,
        viewport: viewport
            .with_title(title)
            .with_app_id("sous")
            .with_inner_size([1440.0, 900.0])
            .with_min_inner_size([900.0, 600.0]),
        renderer,
        // Frame times are measured without waiting for the display's refresh.
        wgpu_options: egui_wgpu::WgpuConfiguration {
            wgpu_setup: {
                let mut setup = egui_wgpu::WgpuSetupCreateNew::without_display_handle();
                setup.instance_descriptor.backends = window_backends();
                egui_wgpu::WgpuSetup::CreateNew(setup)
            },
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
    let captured = std::sync::Arc::new(std::sync::Mutex::new(None));
    let capture_out = captured.clone();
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
            app.capture = capture.map(|path| Capture {
                path,
                frames: 0,
                requested: false,
                shot: Default::default(),
                out: capture_out,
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
    tracing::info!("the window closed");
    let capture = match captured.lock().ok().and_then(|mut g| g.take()) {
        Some(Ok(report)) => Some(report),
        Some(Err(e)) => return Err(format!("could not capture the window: {e}")),
        None => None,
    };
    Ok(WindowOutcome {
        frames: result.lock().ok().and_then(|g| g.clone()),
        capture,
    })
}

/// The wgpu backends a window uses: `WGPU_BACKEND`, else the primary ones (Vulkan, Metal,
/// DX12). wgpu's GL backend is left to eframe's own OpenGL renderer: probing it through EGL
/// logs an error on every X server without a DRI driver (Xvfb).
fn window_backends() -> egui_wgpu::wgpu::Backends {
    egui_wgpu::wgpu::Backends::from_env().unwrap_or(egui_wgpu::wgpu::Backends::PRIMARY)
}

/// Whether wgpu finds any adapter on the backends a window uses.
fn wgpu_adapter_available() -> bool {
    let backends = window_backends();
    let mut desc = egui_wgpu::wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    let instance = egui_wgpu::wgpu::Instance::new(desc);
    !pollster::block_on(instance.enumerate_adapters(backends)).is_empty()
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_clocks_follow_slow_frames_in_full_and_do_not_jump_over_stalls() {
        use super::studio::{MAX_FRAME_SECS, playback_dt};
        // Software rendering draws a frame in 0.1-0.2 s: the clocks move as much.
        for frame in [1.0f32 / 60.0, 0.11, 0.193, 0.45] {
            assert_eq!(playback_dt(frame), f64::from(frame));
        }
        assert_eq!(playback_dt(3.0), MAX_FRAME_SECS);
        assert_eq!(playback_dt(-1.0), 0.0);
    }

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
