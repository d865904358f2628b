//! The studio: the session and the frame that draws it. Each frame takes in the
//! session's background work, lets every panel draw the session and push commands, and
//! applies the commands once.

use std::time::Instant;

use egui::{Key, KeyboardShortcut, Modifiers};

use super::finetune::fine_tune_ui;
use super::menu::menu_ui;
use super::notices::notices_ui;
use super::player::{VideoSource, player_ui};
use super::preview::{PreviewView, preview_ui};
use super::shared::{Outbox, Pick, Picker, ViewOptions};
use super::status::{help_ui, outside_ui, status_ui};
use super::steps_editor::{restore_prompt_ui, steps_ui};
use super::teacher::teacher_ui;
use super::timeline::{CUE_LANE_H, TimelineState, timeline_ui};
use crate::session::{Annotations, Command, PlanFormat, Session, StepsFormat, StudioOptions};

/// A file dialog through rfd (the desktop's portal).
pub fn rfd_picker() -> Picker {
    Box::new(|pick, dir| {
        let d = rfd::FileDialog::new().set_directory(dir);
        match pick {
            Pick::OpenLesson => d
                .add_filter("Lesson", &["json"])
                .set_title("Open a lesson")
                .pick_file(),
            Pick::SaveLessonAs => d
                .add_filter("Lesson", &["json"])
                .set_file_name("lesson.json")
                .save_file(),
            Pick::NewFromVideo => d
                .add_filter("Video", &["mp4", "mkv", "webm", "mov", "avi"])
                .set_title("New lesson from a video")
                .pick_file(),
            Pick::ImportEpic => d.add_filter("EPIC-KITCHENS CSV", &["csv"]).pick_file(),
            Pick::ImportYouCook => d.add_filter("YouCookII JSON", &["json"]).pick_file(),
            Pick::ExportStepsCsv => d
                .add_filter("CSV", &["csv"])
                .set_file_name("steps.csv")
                .save_file(),
            Pick::ExportStepsJson => d
                .add_filter("JSON", &["json"])
                .set_file_name("steps.json")
                .save_file(),
            Pick::ExportPlanCsv => d
                .add_filter("CSV", &["csv"])
                .set_file_name("trajectory.csv")
                .save_file(),
            Pick::ExportPlanRobot => d
                .set_title("A folder for the robot's trajectory (ROS 2 JointTrajectory, MCAP, CSV)")
                .pick_folder(),
            Pick::WhisperFolder => d
                .set_title(
                    "A folder with Whisper's config.json, model.safetensors and tokenizer.json",
                )
                .pick_folder(),
        }
    })
}

/// The whole studio: the session and how it is shown.
pub struct Studio {
    pub session: Session,
    pub view: ViewOptions,
    pub picker: Picker,
    /// The lesson's video decoded for display, for the session's media it was opened for.
    pub video: Option<VideoSource>,
    video_for: Option<u64>,
    pub preview: PreviewView,
    preview_for: Option<u64>,
    timeline: TimelineState,
    /// egui's wgpu device, which the preview draws on when there is one.
    gpu: Option<egui_wgpu::RenderState>,
    /// Frame times of the last frames (seconds), for the status bar and `--bench-frames`.
    pub frame_secs: Vec<f64>,
    last_frame: Option<Instant>,
}

impl Studio {
    /// Opens the studio on `options.lesson`. Never fails: what cannot be opened becomes a
    /// message and an empty lesson.
    pub fn new(options: StudioOptions) -> Self {
        Self::with_session(Session::new(options))
    }

    /// The studio showing `session`.
    pub fn with_session(session: Session) -> Self {
        let mut studio = Self {
            session,
            view: ViewOptions::default(),
            picker: rfd_picker(),
            video: None,
            video_for: None,
            preview: PreviewView::new(None, None),
            preview_for: None,
            timeline: TimelineState::default(),
            gpu: None,
            frame_secs: Vec::new(),
            last_frame: None,
        };
        studio.follow_media();
        studio
    }

    /// Draws the preview on egui's own wgpu device (the window's, kittest's, the
    /// screenshot's) instead of a device of its own.
    pub fn set_gpu(&mut self, gpu: Option<egui_wgpu::RenderState>) {
        self.gpu = gpu;
        let camera = self.preview.camera;
        self.preview = PreviewView::new(self.session.workbench.as_deref(), self.gpu.clone());
        self.preview.camera = camera;
    }

    pub fn has_gpu(&self) -> bool {
        self.gpu.is_some()
    }

    /// Waits for all background work (screenshots, tests).
    pub fn wait_background(&mut self) {
        self.session.wait_background();
    }

    /// Reopens the video and the preview's view when the session opened other media.
    fn follow_media(&mut self) {
        let now = Some(self.session.media_generation);
        if self.video_for != now {
            self.video_for = now;
            self.video = None;
            if let Some(info) = &self.session.video {
                match VideoSource::open(&info.path) {
                    Ok(v) => self.video = Some(v),
                    Err(e) => self
                        .session
                        .apply(Command::VideoFailed(format!("cannot play the video: {e}"))),
                }
            }
        }
        if self.session.video.is_none() {
            self.video = None;
        }
        if self.preview_for != now {
            self.preview_for = now;
            self.preview = PreviewView::new(self.session.workbench.as_deref(), self.gpu.clone());
        }
    }

    /// Asks the picker for a path and turns the answer into a command.
    fn pick(&mut self, pick: Pick) -> Option<Command> {
        let dir = self.session.doc.loaded.dir();
        let path = (self.picker)(pick, &dir)?;
        Some(match pick {
            Pick::OpenLesson => Command::Open(path),
            Pick::SaveLessonAs => Command::SaveAs(path),
            Pick::NewFromVideo => Command::NewFromVideo(path),
            Pick::ImportEpic => Command::Import(path, Annotations::EpicCsv),
            Pick::ImportYouCook => Command::Import(path, Annotations::YouCookJson),
            Pick::ExportStepsCsv => Command::ExportSteps(path, StepsFormat::EpicCsv),
            Pick::ExportStepsJson => Command::ExportSteps(path, StepsFormat::Json),
            Pick::ExportPlanCsv => Command::ExportPlan(path, PlanFormat::Csv),
            Pick::ExportPlanRobot => Command::ExportPlan(path, PlanFormat::Robot),
            Pick::WhisperFolder => Command::SetWhisperDir(path),
        })
    }

    /// Applies what the frame's panels asked for, in order.
    fn apply(&mut self, out: Outbox) {
        for pick in out.picks {
            if let Some(command) = self.pick(pick) {
                self.session.apply(command);
            }
        }
        for command in out.commands {
            self.session.apply(command);
        }
    }

    /// Keyboard shortcuts (not while a text field has the keyboard), as commands.
    fn keys(&mut self, ctx: &egui::Context, out: &mut Outbox) {
        let undo = KeyboardShortcut::new(Modifiers::COMMAND, Key::Z);
        let redo = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
        let save = KeyboardShortcut::new(Modifiers::COMMAND, Key::S);
        // The longer shortcut first: Ctrl+Shift+Z also matches Ctrl+Z.
        if ctx.input_mut(|i| i.consume_shortcut(&redo)) {
            out.push(Command::Redo);
        }
        if ctx.input_mut(|i| i.consume_shortcut(&undo)) {
            out.push(Command::Undo);
        }
        if ctx.input_mut(|i| i.consume_shortcut(&save)) {
            out.push(Command::Save);
        }
        if ctx.input(|i| i.key_pressed(Key::F1)) {
            self.view.show_help = !self.view.show_help;
        }
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let pressed = |k: Key| ctx.input(|i| i.key_pressed(k) && i.modifiers.is_none());
        let shift_tab = ctx.input(|i| i.key_pressed(Key::Tab) && i.modifiers.shift);
        let plain = [
            (Key::Space, Command::TogglePlaying),
            (Key::K, Command::SetPlaying(false)),
            (Key::L, Command::Faster),
            (Key::J, Command::Slower),
            (Key::ArrowRight, Command::StepFrames(1)),
            (Key::ArrowLeft, Command::StepFrames(-1)),
            (Key::A, Command::AddSegment),
        ];
        for (key, command) in plain {
            if pressed(key) {
                out.push(command);
            }
        }
        if shift_tab || pressed(Key::Tab) || pressed(Key::ArrowLeft) || pressed(Key::ArrowRight) {
            // These keys are the studio's, not egui's focus navigation.
            ctx.memory_mut(|m| m.move_focus(egui::FocusDirection::None));
        }
        if shift_tab {
            out.push(Command::SelectPrevious);
        } else if pressed(Key::Tab) {
            out.push(Command::SelectNext);
        }
        if pressed(Key::Backspace) || pressed(Key::Delete) {
            out.push(Command::DeleteSegment);
        }
        if pressed(Key::S) {
            out.push(Command::SeekSegmentStart);
        }
        if pressed(Key::E) {
            out.push(Command::SeekSegmentEnd);
        }
    }

    /// One frame of the whole studio.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        // A second pass of the same frame (after commands) draws again; time does not move.
        let first_pass = ctx.current_pass_index() == 0;
        let now = Instant::now();
        if first_pass {
            if let Some(last) = self.last_frame {
                self.frame_secs.push(now.duration_since(last).as_secs_f64());
                if self.frame_secs.len() > 100_000 {
                    self.frame_secs.drain(..50_000);
                }
            }
            self.last_frame = Some(now);
        }
        let dt = if first_pass {
            f64::from(ctx.input(|i| i.stable_dt)).clamp(0.0, 0.1)
        } else {
            0.0
        };
        self.session.begin_frame(dt);
        self.follow_media();
        let mut out = Outbox::default();
        self.keys(&ctx, &mut out);
        // The keys act before the panels draw, as they did when they were pressed.
        self.apply(std::mem::take(&mut out));
        self.session.request_preview();

        let session = &self.session;
        egui::Panel::top("menu").show(ui, |ui| menu_ui(session, &mut self.view, ui, &mut out));
        egui::Panel::bottom("status").show(ui, |ui| status_ui(session, ui));
        let teacher_mode = self.view.teacher_mode;
        let timeline_h = if teacher_mode {
            132.0 + CUE_LANE_H
        } else {
            132.0
        };
        egui::Panel::bottom("timeline")
            .resizable(false)
            .exact_size(timeline_h)
            .show(ui, |ui| {
                timeline_ui(session, teacher_mode, &mut self.timeline, ui, &mut out)
            });
        egui::Panel::right("steps")
            .resizable(true)
            .default_size(360.0)
            .min_size(280.0)
            .show(ui, |ui| {
                restore_prompt_ui(session, ui, &mut out);
                ui.horizontal(|ui| {
                    ui.selectable_value(&mut self.view.teacher_mode, false, "Steps");
                    ui.selectable_value(&mut self.view.teacher_mode, true, "Teacher");
                });
                ui.separator();
                if self.view.teacher_mode {
                    egui::ScrollArea::vertical()
                        .id_salt("teacher")
                        .show(ui, |ui| teacher_ui(session, ui, &mut out));
                } else {
                    steps_ui(session, ui, &mut out);
                }
            });
        let show_subtitles = self.view.show_subtitles;
        egui::CentralPanel::default().show(ui, |ui| {
            notices_ui(&session.notices, ui, &mut out);
            let avail = ui.available_size();
            ui.columns(2, |cols| {
                player_ui(
                    session,
                    &mut self.video,
                    show_subtitles,
                    &mut cols[0],
                    avail.y,
                    &mut out,
                );
                preview_ui(session, &mut self.preview, &mut cols[1], avail.y, &mut out);
            });
        });
        if self.view.show_help {
            help_ui(&mut self.view, &ctx);
        }
        fine_tune_ui(session, &ctx, &mut out);
        outside_ui(session, &ctx, &mut out);
        if let Some(e) = self.preview.renderer_error.take() {
            self.session.notices.error(e);
        }
        // What a command changed is drawn at once: this pass's picture is replaced by one
        // of the session as the commands left it (egui's second pass).
        if !(out.commands.is_empty() && out.picks.is_empty()) {
            ctx.request_discard("the studio applied commands");
        }
        self.apply(out);
        if self.session.end_frame() {
            ctx.request_repaint();
        }
    }
}
