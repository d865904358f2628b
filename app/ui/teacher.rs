//! The teacher panel: record a spoken instruction, edit the subtitle cues, make segments
//! from them, transcribe the narration, and generate steps from speech alone.

use egui::RichText;

use super::shared::{Outbox, Pick, clock_text};
use crate::features::whisper::FOLDER_HELP;
use crate::media::subtitles::Cue;
use crate::model::lesson_gen::Streams;
use crate::session::{Command, Session};

fn section(ui: &mut egui::Ui, title: &str) {
    ui.add_space(6.0);
    ui.label(RichText::new(title).strong());
}

/// The teacher panel (right side, in teacher mode).
pub fn teacher_ui(session: &Session, ui: &mut egui::Ui, out: &mut Outbox) {
    section(ui, "Spoken instruction");
    ui.horizontal(|ui| match &session.teacher.recorder {
        Some(r) => {
            let secs = r.secs();
            let level = r.level();
            if ui
                .button("⏹ Stop")
                .on_hover_text("Stop and use the take as the lesson's narration")
                .clicked()
            {
                out.push(Command::StopRecording);
            }
            if ui
                .button("↺ Retake")
                .on_hover_text("Throw this take away and record again")
                .clicked()
            {
                out.push(Command::Retake);
            }
            ui.label(
                RichText::new(format!("⏺ {}", clock_text(secs)))
                    .color(egui::Color32::from_rgb(220, 60, 50)),
            );
            ui.add(
                egui::ProgressBar::new(level)
                    .desired_width(90.0)
                    .desired_height(10.0),
            )
            .on_hover_text("input level");
        }
        None => {
            if ui
                .button("⏺ Record")
                .on_hover_text("Record a spoken instruction from the microphone")
                .clicked()
            {
                out.push(Command::StartRecording);
            }
            if session.teacher.last_take.is_some()
                && ui
                    .button("↺ Retake")
                    .on_hover_text("Throw the last take away and record again")
                    .clicked()
            {
                out.push(Command::Retake);
            }
        }
    });
    if let Some(m) = &session.teacher.message {
        ui.label(RichText::new(m).color(ui.visuals().warn_fg_color));
    }
    let lesson = session.doc.lesson();
    ui.label(
        RichText::new(match (&lesson.audio, &lesson.video) {
            (Some(a), _) => format!("Narration: {a}"),
            (None, Some(_)) => "No narration: the video's own sound is used".into(),
            (None, None) => "No narration yet".into(),
        })
        .weak(),
    );

    section(ui, "Subtitle cues");
    if let Some(e) = session.doc.cues_error() {
        ui.label(RichText::new(format!("cannot be edited: {e}")).color(ui.visuals().warn_fg_color));
    }
    ui.horizontal(|ui| {
        if ui
            .button("➕ Cue")
            .on_hover_text("Add a cue at the playhead")
            .clicked()
        {
            out.push(Command::AddCue);
        }
        if ui
            .button("✂ Split cue")
            .on_hover_text("Split the selected cue at the playhead")
            .clicked()
        {
            out.push(Command::SplitCue);
        }
        if ui.button("🗑 Delete cue").clicked() {
            out.push(Command::DeleteCue);
        }
        let n = session.doc.cues().map_or(0, |c| c.cues().len());
        ui.label(RichText::new(format!("{n} cues")).weak());
    });
    // The cues as the buttons above left them.
    let cues: Vec<Cue> = session
        .doc
        .cues()
        .map(|c| c.cues().to_vec())
        .unwrap_or_default();
    match session
        .teacher
        .selected_cue
        .and_then(|i| cues.get(i).map(|c| (i, c)))
    {
        Some((i, cue)) => {
            ui.label(
                RichText::new(format!(
                    "Cue {} of {}: {} – {}",
                    i + 1,
                    cues.len(),
                    clock_text(cue.start_secs),
                    clock_text(cue.end_secs)
                ))
                .weak(),
            );
            let mut text = cue.text.clone();
            let edit = ui.add(
                egui::TextEdit::multiline(&mut text)
                    .char_limit(crate::limits::TEXT_CHARS)
                    .hint_text("what is said")
                    .desired_rows(2)
                    .desired_width(f32::INFINITY),
            );
            edit.widget_info(|| egui::WidgetInfo::labeled(egui::Role::TextInput, true, "cue text"));
            if edit.changed() {
                out.push(Command::SetCueText { index: i, text });
            }
        }
        None => {
            ui.label(RichText::new("Click a cue on the timeline to edit its text").weak());
        }
    }
    if ui
        .button("Segments from cues")
        .on_hover_text("Add a segment for every cue no segment covers")
        .clicked()
    {
        out.push(Command::SegmentsFromCues);
    }

    section(ui, "Steps from speech");
    ui.label(
        RichText::new(
            "The paper's no-camera path: the narration (or the video's sound) and the subtitles, without the pictures.",
        )
        .weak(),
    );
    let busy = session.generation.is_some();
    if ui
        .add_enabled(!busy, egui::Button::new("✨ Generate from speech"))
        .on_hover_text("Generate the steps of every segment a person has not written")
        .clicked()
    {
        out.push(Command::Generate {
            segment: None,
            streams: Streams::Speech,
        });
    }

    section(ui, "Speech to text");
    transcribe_ui(session, ui, out);
    if session.teacher_busy() {
        ui.ctx().request_repaint();
    }
}

/// The speech-to-text part of the teacher panel.
fn transcribe_ui(session: &Session, ui: &mut egui::Ui, out: &mut Outbox) {
    match session.teacher.whisper_dir.clone() {
        None => {
            ui.label(
                RichText::new(format!(
                    "Needs Whisper weights, which sous does not ship: {FOLDER_HELP}."
                ))
                .weak(),
            );
        }
        Some(dir) => {
            ui.label(RichText::new(format!("Whisper: {}", dir.display())).weak());
        }
    }
    ui.horizontal(|ui| {
        if ui.button("Choose Whisper folder…").clicked() {
            out.pick(Pick::WhisperFolder);
        }
        let ready =
            session.teacher.whisper_dir.is_some() && session.teacher.transcription.is_none();
        if ui
            .add_enabled(ready, egui::Button::new("Transcribe"))
            .on_hover_text("Turn the narration into subtitle cues")
            .clicked()
        {
            out.push(Command::Transcribe);
        }
        if let Some(job) = &session.teacher.transcription {
            ui.spinner();
            if job.total_secs > 0.0 {
                ui.label(format!(
                    "{:.0} s of {:.0} s",
                    job.done_secs().min(job.total_secs),
                    job.total_secs
                ));
            }
            if ui
                .button("Cancel")
                .on_hover_text("Stop transcribing; the cues stay as they are")
                .clicked()
            {
                out.push(Command::CancelTranscription);
            }
        }
    });
}
