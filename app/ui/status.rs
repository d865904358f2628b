//! The status bar and the studio's dialogs: keyboard shortcuts and the question about
//! files outside a lesson's folder.

use super::shared::{Outbox, ViewOptions, clock_text};
use crate::session::{Command, Session};

/// The status bar: the lesson and whether it is saved, the model, the sound, the time.
pub fn status_ui(session: &Session, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        let dirty = if session.doc.is_dirty() { " •" } else { "" };
        let title = session
            .doc
            .lesson()
            .metadata
            .title
            .clone()
            .unwrap_or_else(|| session.doc.loaded.name());
        ui.label(format!("{title}{dirty}")).on_hover_text(format!(
            "{}: {}",
            session.doc.path().display(),
            if dirty.is_empty() {
                "saved"
            } else {
                "unsaved edits (autosaved beside the lesson)"
            }
        ));
        ui.separator();
        let model = session
            .model_summary
            .clone()
            .or_else(|| session.model_dir.as_ref().map(|m| m.display().to_string()))
            .map(|m| format!("model: {m}"))
            .unwrap_or_else(|| "no model".into());
        let shown = ui.label(model);
        if let Some(dir) = &session.model_dir {
            shown.on_hover_text(dir.display().to_string());
        }
        ui.separator();
        ui.label(if session.clock.has_sound() {
            "sound on"
        } else {
            "no sound"
        });
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
            ui.label(format!(
                "{} / {}",
                clock_text(session.clock.position_secs()),
                clock_text(session.duration_secs())
            ));
        });
    });
}

/// A window in the middle of the studio, of fixed size, closed by its ✖.
fn dialog<'a>(title: &'a str, open: &'a mut bool) -> egui::Window<'a> {
    egui::Window::new(title)
        .open(open)
        .collapsible(false)
        .resizable(false)
        .anchor(egui::Align2::CENTER_CENTER, egui::Vec2::ZERO)
}

/// Help > About: the version, what sous is, where its documentation and its bundled files
/// are.
pub fn about_ui(view: &mut ViewOptions, ctx: &egui::Context) {
    let mut open = view.show_about;
    dialog("About sous", &mut open).show(ctx, |ui| {
        ui.heading(format!("sous {}", env!("CARGO_PKG_VERSION")));
        ui.label(env!("CARGO_PKG_DESCRIPTION"));
        ui.add_space(6.0);
        egui::Grid::new("about").num_columns(2).show(ui, |ui| {
            ui.strong("Manual");
            ui.label(
                "`man sous` (scripts/install installs it), `sous --help`, `sous COMMAND --help`",
            );
            ui.end_row();
            ui.strong("Documentation");
            ui.label("README.md and docs/ in the source (lesson format, robots, model, results)");
            ui.end_row();
            if let Ok(bundle) = crate::bundle::get() {
                ui.strong("Sample lessons");
                ui.label(bundle.assets.join("lessons").display().to_string());
                ui.end_row();
                ui.strong("Bundled model");
                ui.label(bundle.model.display().to_string());
                ui.end_row();
            }
            ui.strong("Licence");
            ui.label("MIT; the EPIC-KITCHENS-100 class lists CC BY-NC 4.0 (assets/vocab/epic100)");
            ui.end_row();
        });
    });
    view.show_about = open;
}

/// Edit > Preferences: the name a person's step changes are signed with (`by` in the
/// lesson), remembered in the settings file.
pub fn preferences_ui(
    session: &Session,
    view: &mut ViewOptions,
    ctx: &egui::Context,
    out: &mut Outbox,
) {
    let Some(mut name) = view.preferences.take() else {
        return;
    };
    let mut open = true;
    let mut done = false;
    dialog("Preferences", &mut open).show(ctx, |ui| {
        ui.horizontal(|ui| {
            ui.label("Your name");
            let login = session.login_name();
            let field = ui.add(
                egui::TextEdit::singleline(&mut name)
                    .char_limit(crate::limits::TEXT_CHARS)
                    .hint_text(login)
                    .desired_width(220.0),
            );
            field.widget_info(|| {
                let mut info = egui::WidgetInfo::text_edit(true, "", &name, "");
                info.label = Some("your name".into());
                info
            });
            if field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)) {
                out.push(Command::SetAuthor(Some(name.clone())));
                done = true;
            }
        });
        ui.label(
            egui::RichText::new(
                "signs the steps you change (`by` in the lesson); empty: your login name",
            )
            .small()
            .weak(),
        );
        ui.horizontal(|ui| {
            if ui.button("Save").clicked() {
                out.push(Command::SetAuthor(Some(name.clone())));
                done = true;
            }
            if ui.button("Cancel").clicked() {
                done = true;
            }
        });
        if let Some(file) = &session.options.settings_file {
            ui.label(
                egui::RichText::new(format!("kept in {}", file.display()))
                    .small()
                    .weak(),
            );
        }
    });
    if open && !done {
        view.preferences = Some(name);
    }
}

/// The keyboard shortcuts (F1).
pub fn help_ui(view: &mut ViewOptions, ctx: &egui::Context) {
    let mut open = view.show_help;
    dialog("Keyboard shortcuts", &mut open).show(ctx, |ui| {
        egui::Grid::new("keys").striped(true).show(ui, |ui| {
            for (k, what) in SHORTCUTS {
                ui.strong(*k);
                ui.label(*what);
                ui.end_row();
            }
        });
    });
    view.show_help = open;
}

/// Every shortcut, as the help overlay lists it.
pub const SHORTCUTS: &[(&str, &str)] = &[
    ("Space", "play / pause"),
    ("J", "shuttle back (2 s; slower while fast-forwarding)"),
    ("K", "pause"),
    ("L", "play; faster while playing (up to 2x)"),
    ("Left / Right", "previous / next frame (arrow keys)"),
    ("A", "add a segment at the playhead"),
    ("Tab / Shift+Tab", "next / previous segment"),
    ("Backspace", "delete the selected segment"),
    ("S / E", "jump to the selected segment's start / end"),
    ("X", "split the selected segment at the playhead"),
    ("M", "merge the selected segment with the next"),
    (
        "I / O",
        "set the selected segment's start / end at the playhead",
    ),
    (
        "Alt+Left / Alt+Right",
        "move the selected segment's start a frame",
    ),
    (
        "Alt+Shift+Left / Right",
        "move the selected segment's end a frame",
    ),
    ("P", "play the selected segment"),
    ("Shift+P", "loop the selected segment (again: stop)"),
    (
        "+ / -",
        "zoom the timeline in / out (also Ctrl+wheel; the wheel scrolls)",
    ),
    (
        "Z / Shift+Z",
        "fit the selected segment / the whole video on the timeline",
    ),
    ("Ctrl+Z / Ctrl+Shift+Z", "undo / redo"),
    ("Ctrl+S", "save"),
    ("Ctrl+Q", "quit (asks first about unsaved edits)"),
    ("F1", "this help"),
];

/// The question "open a lesson that names files outside its folder?", as a modal window.
pub fn outside_ui(session: &Session, ctx: &egui::Context, out: &mut Outbox) {
    let Some((path, files)) = &session.confirm_outside else {
        return;
    };
    let mut answer = None;
    egui::Modal::new(egui::Id::unique("sous").with("confirm outside")).show(ctx, |ui| {
        ui.set_max_width(560.0);
        ui.heading("Open a lesson that names files outside its folder?");
        ui.label(path.display().to_string());
        ui.add_space(6.0);
        for o in files {
            ui.label(format!("{}: {}", o.field, o.path.display()));
        }
        ui.add_space(6.0);
        ui.label(
            "A lesson can name any file you can read. Open it only if you trust where \
             it came from; these files are then allowed for this lesson.",
        );
        ui.horizontal(|ui| {
            if ui.button("Open it").clicked() {
                answer = Some(true);
            }
            if ui.button("Cancel").clicked() {
                answer = Some(false);
            }
        });
    });
    if let Some(open) = answer {
        out.push(Command::AnswerOutside(open));
    }
}

/// The answer to "save the edits before closing?".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CloseAnswer {
    Save,
    Discard,
    Cancel,
}

/// Asks what to do with unsaved edits when the window is closed, as a modal window.
pub fn close_prompt_ui(session: &Session, ctx: &egui::Context) -> Option<CloseAnswer> {
    let mut answer = None;
    let modal = egui::Modal::new(egui::Id::unique("sous").with("close prompt")).show(ctx, |ui| {
        ui.set_max_width(480.0);
        ui.heading("Save the changes before closing?");
        ui.label(session.doc.path().display().to_string());
        ui.add_space(6.0);
        ui.label("The lesson has edits that are not saved.");
        ui.horizontal(|ui| {
            if ui.button("Save").clicked() {
                answer = Some(CloseAnswer::Save);
            }
            if ui
                .button("Discard")
                .on_hover_text("close without saving; the edits are lost")
                .clicked()
            {
                answer = Some(CloseAnswer::Discard);
            }
            if ui.button("Cancel").clicked() {
                answer = Some(CloseAnswer::Cancel);
            }
        });
    });
    if modal.should_close() && answer.is_none() {
        answer = Some(CloseAnswer::Cancel);
    }
    answer
}
