//! The menu bar: every action of the studio, as commands, file dialogs and view options.

use egui::RichText;

use super::shared::{Outbox, Pick, ViewOptions};
use crate::session::rehearsal::Scope;
use crate::session::{Command, Session};

/// The menu bar: File, Scene, Edit, View, Model, Help.
pub fn menu_ui(session: &Session, view: &mut ViewOptions, ui: &mut egui::Ui, out: &mut Outbox) {
    egui::MenuBar::new().ui(ui, |ui| {
        ui.menu_button("File", |ui| {
            if ui.button("Open lesson…").clicked() {
                out.pick(Pick::OpenLesson);
            }
            if ui.button("Save  (Ctrl+S)").clicked() {
                out.push(Command::Save);
            }
            if ui.button("Save as…").clicked() {
                out.pick(Pick::SaveLessonAs);
            }
            ui.menu_button("Recent lessons", |ui| {
                let recent = session.recent.paths();
                if recent.is_empty() {
                    ui.label("none yet");
                }
                for p in recent {
                    if ui.button(p.display().to_string()).clicked() {
                        out.push(Command::Open(p.clone()));
                    }
                }
            });
            ui.separator();
            if ui.button("New lesson from a video…").clicked() {
                out.pick(Pick::NewFromVideo);
            }
            ui.menu_button("Import segments", |ui| {
                if ui.button("EPIC-KITCHENS CSV…").clicked() {
                    out.pick(Pick::ImportEpic);
                }
                if ui.button("YouCookII JSON…").clicked() {
                    out.pick(Pick::ImportYouCook);
                }
            });
            ui.menu_button("Export", |ui| {
                if ui.button("Steps as CSV (EPIC columns)…").clicked() {
                    out.pick(Pick::ExportStepsCsv);
                }
                if ui.button("Steps as JSON…").clicked() {
                    out.pick(Pick::ExportStepsJson);
                }
                if ui
                    .button("Plan of the lesson: joint trajectory CSV…")
                    .clicked()
                {
                    out.pick(Pick::ExportPlanCsv);
                }
                if ui
                    .button("Plan of the lesson for the robot (ROS 2, MCAP)…")
                    .clicked()
                {
                    out.pick(Pick::ExportPlanRobot);
                }
                let segment = session.selected.filter(|_| {
                    session.rehearsal.scope == Scope::Segment && session.rehearsal.plan.is_some()
                });
                if ui
                    .add_enabled(
                        segment.is_some(),
                        egui::Button::new(match segment {
                            Some(i) => format!("Plan of segment {} only, for the robot…", i + 1),
                            None => "Plan of the selected segment, for the robot…".into(),
                        }),
                    )
                    .on_disabled_hover_text("Select a segment and preview it first")
                    .clicked()
                {
                    out.pick(Pick::ExportSegmentRobot);
                }
            });
            ui.separator();
            if ui.button("Quit  (Ctrl+Q)").clicked() {
                view.quit = true;
            }
        });
        ui.menu_button("Scene", |ui| scene_menu_ui(session, ui, out));
        ui.menu_button("Edit", |ui| {
            let undo = session
                .doc
                .undo_label()
                .map(|l| format!("Undo {l}  (Ctrl+Z)"));
            if ui
                .add_enabled(
                    undo.is_some(),
                    egui::Button::new(undo.unwrap_or("Undo".into())),
                )
                .clicked()
            {
                out.push(Command::Undo);
            }
            let redo = session
                .doc
                .redo_label()
                .map(|l| format!("Redo {l}  (Ctrl+Shift+Z)"));
            if ui
                .add_enabled(
                    redo.is_some(),
                    egui::Button::new(redo.unwrap_or("Redo".into())),
                )
                .clicked()
            {
                out.push(Command::Redo);
            }
            ui.separator();
            if ui.button("Add segment at the playhead  (A)").clicked() {
                out.push(Command::AddSegment);
            }
            if ui.button("Split segment at the playhead").clicked() {
                out.push(Command::SplitSegment);
            }
            if ui.button("Merge with the next segment").clicked() {
                out.push(Command::MergeSegment);
            }
            if ui.button("Delete segment  (Backspace)").clicked() {
                out.push(Command::DeleteSegment);
            }
            ui.separator();
            if ui.button("Preferences…").clicked() {
                view.preferences = Some(session.author.clone().unwrap_or_default());
            }
        });
        ui.menu_button("View", |ui| {
            ui.checkbox(&mut view.show_subtitles, "Subtitles on the video");
            ui.separator();
            let scope = session.rehearsal.scope;
            for (s, name) in [
                (Scope::Segment, "Preview the segment"),
                (Scope::Lesson, "Preview the lesson"),
            ] {
                if ui.radio(scope == s, name).clicked() && scope != s {
                    out.push(Command::SetScope(s));
                }
            }
            ui.separator();
            ui.checkbox(&mut view.teacher_mode, "Teacher mode");
        });
        ui.menu_button("Model", |ui| {
            if ui.button("Fine-tune on my corrections…").clicked() {
                out.push(Command::OpenFineTune);
            }
            ui.separator();
            ui.label(RichText::new("Generate with").weak());
            for (label, dir) in session.model_choices() {
                let current = session.model_dir.as_ref() == Some(&dir);
                if ui
                    .radio(current, label)
                    .on_hover_text(dir.display().to_string())
                    .clicked()
                    && !current
                {
                    out.push(Command::SetModel(dir));
                }
            }
        });
        ui.menu_button("Help", |ui| {
            if ui.button("Keyboard shortcuts  (F1)").clicked() {
                view.show_help = true;
            }
            if ui.button("About sous").clicked() {
                view.show_about = true;
            }
        });
    });
}

/// The Scene menu: the workbench the lesson is planned and previewed in (a scene file, one
/// sous ships, or the scene moved to where a photo shows its objects).
fn scene_menu_ui(session: &Session, ui: &mut egui::Ui, out: &mut Outbox) {
    let current = session.doc.lesson().scene.as_deref();
    ui.label(
        RichText::new(match current {
            Some(s) => format!("The lesson's scene: {s}"),
            None => "The lesson names no scene".to_string(),
        })
        .weak(),
    );
    ui.separator();
    for name in crate::paths::bundled_scene_names() {
        let named = format!("{}{name}", crate::paths::BUNDLED_SCENE_PREFIX);
        if ui
            .radio(
                current == Some(named.as_str()),
                format!("The bundled {name}"),
            )
            .on_hover_text(format!("sous's own scene, named {named} in the lesson"))
            .clicked()
            && current != Some(named.as_str())
        {
            out.push(Command::UseBundledScene(name));
        }
    }
    if ui.button("Choose a scene file…").clicked() {
        out.pick(Pick::SceneFile);
    }
    ui.separator();
    if ui
        .add_enabled(
            session.workbench.is_some(),
            egui::Button::new("Locate objects from a photo…"),
        )
        .on_hover_text(
            "Moves the scene's tagged objects to where a photo of the workbench shows them",
        )
        .clicked()
    {
        out.pick(Pick::LocatePhoto);
    }
}
