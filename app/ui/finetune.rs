//! The "Fine-tune on my corrections" dialog: what the corrections are, the run's progress,
//! the old and the new model's scores, and the choice to use the new one.

use egui::RichText;

use super::shared::Outbox;
use crate::model::finetune::FineTuneReport;
use crate::session::finetune::FineTuneOutcome;
use crate::session::{Command, Session};

fn scores_grid(ui: &mut egui::Ui, report: &FineTuneReport) {
    egui::Grid::new("fine-tune scores")
        .striped(true)
        .show(ui, |ui| {
            ui.label("");
            ui.strong("METEOR");
            ui.strong("BLEU-1");
            ui.strong("BLEU-2");
            ui.strong("action error");
            ui.end_row();
            for (name, s) in [("current model", &report.old), ("fine-tuned", &report.new)] {
                ui.label(name);
                ui.label(format!("{:.3}", s.meteor));
                ui.label(format!("{:.3}", s.bleu1));
                ui.label(format!("{:.3}", s.bleu2));
                ui.label(format!("{:.3}", s.action_error));
                ui.end_row();
            }
        });
}

/// The fine-tuning window.
pub fn fine_tune_ui(session: &Session, ctx: &egui::Context, out: &mut Outbox) {
    if !session.finetune.open {
        return;
    }
    let mut open = true;
    egui::Window::new("Fine-tune on my corrections")
        .open(&mut open)
        .collapsible(false)
        .resizable(false)
        .default_width(420.0)
        .anchor(egui::Align2::CENTER_CENTER, egui::Vec2::ZERO)
        .show(ctx, |ui| {
            ui.label(
                RichText::new(
                    "The segments whose steps you wrote or edited, in this lesson and your recent lessons, train the model in use. A quarter of them is held out to score the current and the new model.",
                )
                .weak(),
            );
            if let Some(found) = &session.finetune.found {
                ui.label(found);
            }
            ui.separator();
            if let Some(job) = &session.finetune.job {
                let (done, total) = job.progress();
                let fraction = if total > 0 { done as f32 / total as f32 } else { 0.0 };
                ui.add(
                    egui::ProgressBar::new(fraction)
                        .text(format!("training: batch {done} of {total}")),
                );
                if ui.button("Cancel").clicked() {
                    out.push(Command::CancelFineTune);
                }
                ui.ctx().request_repaint();
                return;
            }
            match &session.finetune.outcome {
                None => {
                    if ui.button("Start").clicked() {
                        out.push(Command::StartFineTune);
                    }
                }
                Some(FineTuneOutcome::Done(report)) => {
                    ui.label(format!(
                        "Trained on {} clip(s) for {} epochs; scored on {} held-out clip(s):",
                        report.train_clips, report.epochs, report.held_out_clips
                    ));
                    scores_grid(ui, report);
                    ui.horizontal(|ui| {
                        if report.improved() {
                            if ui.button("Use the fine-tuned model").clicked() {
                                out.push(Command::AcceptFineTune);
                            }
                        } else {
                            ui.label(
                                RichText::new("Not better: the current model stays in use.")
                                    .color(ui.visuals().warn_fg_color),
                            );
                        }
                        if ui.button("Discard").clicked() {
                            out.push(Command::DiscardFineTune);
                        }
                    });
                }
                Some(FineTuneOutcome::Cancelled) => {
                    ui.label("Cancelled; the current model stays in use.");
                    if ui.button("Start again").clicked() {
                        out.push(Command::StartFineTune);
                    }
                }
                Some(FineTuneOutcome::Failed(e)) => {
                    ui.label(RichText::new(e).color(ui.visuals().error_fg_color));
                    if ui.button("Start again").clicked() {
                        out.push(Command::StartFineTune);
                    }
                }
            }
        });
    if !open {
        out.push(Command::CloseFineTune);
    }
}
