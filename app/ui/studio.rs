//! The studio: the session and the frame that draws it. Each frame takes in the
//! session's background work, lets every panel draw the session and push commands, and
//! applies the commands once.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use egui::{Key, KeyboardShortcut, Modifiers};

use super::finetune::fine_tune_ui;
use super::locate::{LocateView, locate_ui};
use super::menu::menu_ui;
use super::notices::notices_ui;
use super::player::{VideoSource, player_ui};
use super::preview::{PreviewView, preview_ui};
use super::shared::{Outbox, Pick, Picked, Picker, ViewOptions, Wants};
use super::status::{CloseAnswer, close_prompt_ui, help_ui, outside_ui, status_ui};
use super::steps_editor::{restore_prompt_ui, steps_ui};
use super::teacher::teacher_ui;
use super::timeline::{TimelineState, timeline_height, timeline_ui};
use crate::session::{Annotations, Command, Edge, PlanFormat, Session, StepsFormat, StudioOptions};

/// A file dialog through rfd: the desktop's portal, else zenity. When neither answers (rfd
/// then returns at once, sooner than a person can), the answer is [`Picked::NoDialog`].
pub fn rfd_picker() -> Picker {
    Box::new(|pick, dir| {
        let mut d = rfd::FileDialog::new()
            .set_directory(dir)
            .set_title(pick.title());
        let ext = pick.extensions();
        if !ext.is_empty() {
            d = d.add_filter(pick.title(), ext);
        }
        if let Some(name) = pick.file_name() {
            d = d.set_file_name(name);
        }
        let asked = Instant::now();
        let chosen = match pick.wants() {
            Wants::File => d.pick_file(),
            Wants::NewFile => d.save_file(),
            Wants::Folder => d.pick_folder(),
        };
        match chosen {
            Some(path) => Picked::Chosen(path),
            None if asked.elapsed() < NO_DIALOG_WITHIN => Picked::NoDialog,
            None => Picked::Cancelled,
        }
    })
}

/// A dialog that is answered sooner than this was never shown.
const NO_DIALOG_WITHIN: Duration = Duration::from_millis(250);

/// The studio's own file dialog (egui_file), for desktops without a dialog service.
fn builtin_dialog(pick: Pick, dir: &Path) -> egui_file::FileDialog {
    let dialog = match pick.wants() {
        Wants::File => egui_file::FileDialog::open_file(),
        Wants::NewFile => egui_file::FileDialog::save_file(),
        Wants::Folder => egui_file::FileDialog::select_folder(),
    };
    let mut dialog = dialog
        .title(pick.title())
        .initial_path(dir)
        .id(egui::Id::unique("sous").with("file dialog"));
    if let Some(name) = pick.file_name() {
        dialog = dialog.default_filename(name);
    }
    let ext = pick.extensions();
    if !ext.is_empty() {
        dialog = dialog.show_files_filter(Box::new(move |p: &Path| {
            p.extension()
                .is_some_and(|e| ext.iter().any(|x| e.eq_ignore_ascii_case(x)))
        }));
    }
    dialog.open();
    dialog
}

/// Where closing the window stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Closing {
    #[default]
    No,
    /// Asking "save, discard or cancel?" about unsaved edits.
    Asking,
    /// Closing: the edits were saved, or there were none.
    Approved,
    /// Closing, and the unsaved edits are thrown away (their autosave too).
    Discarded,
}

/// The command a path chosen in a file dialog gives; `None` for the dialogs whose answer is
/// a question of its own (see `Studio::picked`).
fn command_for(pick: Pick, path: PathBuf) -> Option<Command> {
    Some(match pick {
        Pick::OpenLesson => Command::Open(path),
        Pick::SaveLessonAs => Command::SaveAs(path),
        Pick::NewFromVideo | Pick::NewLessonFolder => return None,
        Pick::ImportEpic => Command::Import(path, Annotations::EpicCsv),
        Pick::ImportYouCook => Command::Import(path, Annotations::YouCookJson),
        Pick::ExportStepsCsv => Command::ExportSteps(path, StepsFormat::EpicCsv),
        Pick::ExportStepsJson => Command::ExportSteps(path, StepsFormat::Json),
        Pick::ExportPlanCsv => Command::ExportPlan(path, PlanFormat::Csv),
        Pick::ExportPlanRobot => Command::ExportPlan(path, PlanFormat::Robot),
        Pick::ExportSegmentRobot => Command::ExportPlan(path, PlanFormat::RobotSegment),
        Pick::WhisperFolder => Command::SetWhisperDir(path),
        Pick::LocatePhoto => Command::LocateObjects(path),
        Pick::SceneFile => Command::UseSceneFile(path),
    })
}

/// The whole studio: the session and how it is shown.
pub struct Studio {
    pub session: Session,
    pub view: ViewOptions,
    pub picker: Picker,
    /// False once the desktop showed no dialog: the studio's own is used from then on.
    pub native_dialogs: bool,
    /// The studio's own file dialog while it is open.
    builtin: Option<(Pick, egui_file::FileDialog)>,
    /// Where closing the window stands.
    pub closing: Closing,
    /// The lesson's video decoded for display, for the session's media it was opened for.
    pub video: Option<VideoSource>,
    video_for: Option<u64>,
    pub preview: PreviewView,
    preview_for: Option<u64>,
    locate: LocateView,
    pub timeline: TimelineState,
    /// egui's wgpu device, which the preview draws on when there is one.
    gpu: Option<egui_wgpu::RenderState>,
    /// Frame times of the last frames (seconds), for the status bar and `--bench-frames`.
    pub frame_secs: Vec<f64>,
    last_frame: Option<Instant>,
    /// While the preview played: its seconds at 1x, and the wall-clock seconds they took
    /// (`--bench-frames` reports the ratio, 1 at real time).
    pub preview_clock: (f64, f64),
    /// The video of File > New lesson, while where its lesson goes is asked.
    new_from: Option<PathBuf>,
    /// The window title last sent.
    title_sent: Option<String>,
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
            native_dialogs: true,
            builtin: None,
            closing: Closing::No,
            video: None,
            video_for: None,
            preview: PreviewView::new(None, None),
            preview_for: None,
            locate: LocateView::default(),
            timeline: TimelineState::default(),
            gpu: None,
            frame_secs: Vec::new(),
            last_frame: None,
            preview_clock: (0.0, 0.0),
            new_from: None,
            title_sent: None,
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

    /// Waits for all background work (screenshots, tests), and for the video's frame at
    /// the playhead.
    pub fn wait_background(&mut self) {
        self.session.wait_background();
        self.wait_video();
    }

    /// Waits for the video's frame at the playhead (not for the rest of the background
    /// work).
    pub fn wait_video(&mut self) {
        self.follow_media();
        let t = self.session.clock.position_secs();
        if let Some(v) = &mut self.video
            && let Err(e) = v.settle(t)
        {
            self.video = None;
            self.session.apply(Command::VideoFailed(format!(
                "cannot decode the video: {e}"
            )));
        }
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

    /// Asks for a path: the desktop's dialog, or the studio's own when there is none (it
    /// answers in a later frame).
    fn pick(&mut self, pick: Pick) -> Option<Command> {
        let dir = match (pick, &self.new_from) {
            // The new lesson's folder is offered beside its video.
            (Pick::NewLessonFolder, Some(video)) => crate::paths::folder_of(video).to_path_buf(),
            _ => self.session.doc.loaded.dir(),
        };
        if self.native_dialogs {
            match (self.picker)(pick, &dir) {
                Picked::Chosen(path) => return self.picked(pick, path),
                Picked::Cancelled => {
                    self.new_from = None;
                    return None;
                }
                Picked::NoDialog => {
                    self.native_dialogs = false;
                    self.session.notices.info(
                        "the desktop shows no file dialog (no xdg-desktop-portal, no zenity): \
                         using the studio's own",
                    );
                }
            }
        }
        self.builtin = Some((pick, builtin_dialog(pick, &dir)));
        None
    }

    /// What a path chosen in a dialog does: a command, or for File > New lesson's video the
    /// next question (where the lesson's folder goes).
    fn picked(&mut self, pick: Pick, path: PathBuf) -> Option<Command> {
        match pick {
            Pick::NewFromVideo => {
                self.new_from = Some(path);
                self.pick(Pick::NewLessonFolder)
            }
            Pick::NewLessonFolder => {
                let video = self.new_from.take()?;
                Some(Command::NewLesson {
                    video,
                    folder: path,
                })
            }
            _ => command_for(pick, path),
        }
    }

    /// The window's title: the open lesson's name and file, marked while it has unsaved
    /// edits.
    pub fn window_title(&self) -> String {
        let loaded = &self.session.doc.loaded;
        format!(
            "{}{} ({}) - sous studio",
            if self.session.doc.is_dirty() {
                "* "
            } else {
                ""
            },
            loaded.name(),
            loaded.path.display()
        )
    }

    /// The studio's own file dialog, while it is open; the path chosen becomes a command.
    fn builtin_dialog_ui(&mut self, ctx: &egui::Context, out: &mut Outbox) {
        let Some((pick, dialog)) = &mut self.builtin else {
            return;
        };
        dialog.show(ctx);
        match dialog.state() {
            egui_file::State::Open => {}
            egui_file::State::Selected => {
                let (pick, path) = (*pick, dialog.path().map(Path::to_path_buf));
                self.builtin = None;
                if let Some(command) = path.and_then(|p| self.picked(pick, p)) {
                    out.push(command);
                }
            }
            egui_file::State::Closed | egui_file::State::Cancelled => {
                self.builtin = None;
                self.new_from = None;
            }
        }
    }

    /// Whether the studio's own file dialog is open (tests).
    pub fn builtin_dialog_open(&self) -> Option<Pick> {
        self.builtin.as_ref().map(|(p, _)| *p)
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

    /// Files dropped on the window become commands; while files are dragged over it, it
    /// says what dropping them does.
    fn drops(&mut self, ctx: &egui::Context, out: &mut Outbox) {
        let (dropped, hovered): (Vec<PathBuf>, Vec<PathBuf>) = ctx.input(|i| {
            (
                i.raw
                    .dropped_files
                    .iter()
                    .map(|f| f.path().to_path_buf())
                    .collect(),
                i.raw
                    .hovered_files
                    .iter()
                    .filter_map(|f| f.path.clone())
                    .collect(),
            )
        });
        for path in dropped {
            if crate::session::files::dropped_kind(&path)
                == Some(crate::session::files::Dropped::Video)
            {
                // Where the new lesson's folder goes is asked, as File > New lesson does.
                self.new_from = Some(path);
                out.pick(Pick::NewLessonFolder);
            } else {
                out.push(Command::Dropped(path));
            }
        }
        if !hovered.is_empty() {
            let names: Vec<String> = hovered
                .iter()
                .map(|p| {
                    p.file_name()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .into_owned()
                })
                .collect();
            let painter = ctx.layer_painter(egui::LayerId::new(
                egui::Order::Foreground,
                egui::Id::unique("sous").with("drop"),
            ));
            let screen = ctx.content_rect();
            painter.rect_filled(screen, 0.0, egui::Color32::from_black_alpha(160));
            painter.text(
                screen.center(),
                egui::Align2::CENTER_CENTER,
                format!(
                    "Drop to open {}\n(a lesson, a video, subtitles or annotations)",
                    names.join(", ")
                ),
                egui::FontId::proportional(20.0),
                egui::Color32::WHITE,
            );
        }
    }

    /// File > Quit and Ctrl+Q: with unsaved edits it asks first (save, discard or cancel),
    /// as closing the window does; otherwise the window closes.
    fn quit(&mut self, ctx: &egui::Context) {
        if self.closing != Closing::No {
            return;
        }
        if self.session.doc.is_dirty() {
            self.closing = Closing::Asking;
        } else {
            self.closing = Closing::Approved;
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    /// Closing the window with unsaved edits asks first: save, discard or cancel.
    fn close_requests(&mut self, ctx: &egui::Context) {
        if ctx.input(|i| i.viewport().close_requested())
            && self.closing == Closing::No
            && self.session.doc.is_dirty()
        {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.closing = Closing::Asking;
        }
        if self.closing != Closing::Asking {
            return;
        }
        match close_prompt_ui(&self.session, ctx) {
            None => {}
            Some(CloseAnswer::Cancel) => self.closing = Closing::No,
            Some(CloseAnswer::Save) => {
                self.session.apply(Command::Save);
                if self.session.doc.is_dirty() {
                    // Not saved: the message says why, and the window stays.
                    self.closing = Closing::No;
                } else {
                    self.closing = Closing::Approved;
                    ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                }
            }
            Some(CloseAnswer::Discard) => {
                self.session.doc.discard_autosave();
                self.closing = Closing::Discarded;
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
    }

    /// Keyboard shortcuts (not while a text field has the keyboard), as commands.
    fn keys(&mut self, ctx: &egui::Context, out: &mut Outbox) {
        let undo = KeyboardShortcut::new(Modifiers::COMMAND, Key::Z);
        let redo = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
        let save = KeyboardShortcut::new(Modifiers::COMMAND, Key::S);
        let quit = KeyboardShortcut::new(Modifiers::COMMAND, Key::Q);
        if ctx.input_mut(|i| i.consume_shortcut(&quit)) {
            self.view.quit = true;
        }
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
        let editing = [
            (Key::X, Command::SplitSegment),
            (Key::M, Command::MergeSegment),
            (Key::I, Command::EdgeToPlayhead(Edge::Start)),
            (Key::O, Command::EdgeToPlayhead(Edge::End)),
            (Key::P, Command::PlaySegment),
        ];
        for (key, command) in editing {
            if pressed(key) {
                out.push(command);
            }
        }
        let (shift, alt, alt_shift) = ctx.input(|i| {
            let m = i.modifiers;
            (
                m.shift_only(),
                m.alt && !m.shift && !m.command && !m.ctrl,
                m.alt && m.shift && !m.command && !m.ctrl,
            )
        });
        let key = |k: Key| ctx.input(|i| i.key_pressed(k));
        if shift && key(Key::P) {
            out.push(Command::LoopSegment);
        }
        for (k, frames) in [(Key::ArrowLeft, -1), (Key::ArrowRight, 1)] {
            if key(k) && (alt || alt_shift) {
                let edge = if alt { Edge::Start } else { Edge::End };
                out.push(Command::NudgeEdge { edge, frames });
            }
        }
        // The timeline's zoom is the view's, not the lesson's.
        let duration = self.session.duration_secs();
        let playhead = self.session.clock.position_secs();
        let plain_or_shift = ctx.input(|i| i.modifiers.is_none() || i.modifiers.shift_only());
        if plain_or_shift && (key(Key::Plus) || key(Key::Equals)) {
            self.timeline.zoom_step(true, playhead, duration);
        }
        if pressed(Key::Minus) {
            self.timeline.zoom_step(false, playhead, duration);
        }
        if pressed(Key::Z) {
            if let Some(s) = self.session.selected_segment() {
                self.timeline.fit(s.start_secs, s.end_secs, duration);
            }
        } else if shift && key(Key::Z) {
            self.timeline.fit_all();
        }
    }

    /// One frame of the whole studio.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        // A second pass of the same frame (after commands) draws again; time does not move.
        let first_pass = ctx.current_pass_index() == 0;
        let now = Instant::now();
        let mut wall = None;
        if first_pass {
            if let Some(last) = self.last_frame {
                let secs = now.duration_since(last).as_secs_f64();
                wall = Some(secs);
                self.frame_secs.push(secs);
                if self.frame_secs.len() > 100_000 {
                    self.frame_secs.drain(..50_000);
                }
            }
            self.last_frame = Some(now);
        }
        let dt = if first_pass {
            playback_dt(ctx.input(|i| i.stable_dt))
        } else {
            0.0
        };
        let (was_playing, was_at) = (
            self.session.rehearsal.playing,
            self.session.rehearsal.time_secs,
        );
        self.session.begin_frame(dt);
        if let Some(wall) = wall
            && was_playing
            && self.session.rehearsal.playing
        {
            let r = &self.session.rehearsal;
            self.preview_clock.0 += (r.time_secs - was_at) / r.speed.max(1e-6);
            self.preview_clock.1 += wall;
        }
        self.follow_media();
        let title = self.window_title();
        if self.title_sent.as_ref() != Some(&title) {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.title_sent = Some(title);
        }
        let mut out = Outbox::default();
        self.drops(&ctx, &mut out);
        self.keys(&ctx, &mut out);
        // The keys act before the panels draw, as they did when they were pressed.
        self.apply(std::mem::take(&mut out));
        self.session.request_preview();

        let session = &self.session;
        egui::Panel::top("menu").show(ui, |ui| menu_ui(session, &mut self.view, ui, &mut out));
        egui::Panel::bottom("status").show(ui, |ui| status_ui(session, ui));
        let teacher_mode = self.view.teacher_mode;
        let timeline_h = timeline_height(session, teacher_mode);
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
        let central = egui::CentralPanel::default().show(ui, |ui| {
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
        notices_ui(&session.notices, central.response.rect, &ctx, &mut out);
        if self.view.show_help {
            help_ui(&mut self.view, &ctx);
        }
        if self.view.show_about {
            super::status::about_ui(&mut self.view, &ctx);
        }
        super::status::preferences_ui(session, &mut self.view, &ctx, &mut out);
        fine_tune_ui(session, &ctx, &mut out);
        locate_ui(session, &mut self.locate, &ctx, &mut out);
        outside_ui(session, &ctx, &mut out);
        self.builtin_dialog_ui(&ctx, &mut out);
        if std::mem::take(&mut self.view.quit) {
            self.quit(&ctx);
        }
        self.close_requests(&ctx);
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

/// How far the clocks move in a frame: the frame's time, so the video (without sound) and
/// the preview play at real time however slowly the frames are drawn (under software
/// rendering a frame takes about 0.1-0.2 s), up to half a second, beyond which a stall (the
/// window hidden, the machine busy) is not jumped over.
pub fn playback_dt(stable_dt: f32) -> f64 {
    f64::from(stable_dt).clamp(0.0, MAX_FRAME_SECS)
}

/// The longest frame the clocks follow in full ([`playback_dt`]).
pub const MAX_FRAME_SECS: f64 = 0.5;
