//! "Fine-tune on my corrections": the segments a demonstrator wrote or edited train the
//! model in the background; the old and the new model are scored on held-out corrections and
//! the studio switches only when the user accepts a better model.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, TryRecvError, channel};

use egui::RichText;

use super::studio::Studio;
use crate::lesson::LoadedLesson;
use crate::media::subtitles::SubtitleTrack;
use crate::model::checkpoint;
use crate::model::finetune::{
    FineTuneOptions, FineTuneReport, correction_examples, fine_tune, model_summary,
};
use crate::model::train::{TrainControl, TrainError};
use crate::steps::Vocabulary;

/// What the fine-tuning reports when it ends.
#[derive(Debug)]
pub enum FineTuneOutcome {
    Done(Box<FineTuneReport>),
    Cancelled,
    Failed(String),
}

/// A running fine-tuning.
pub struct FineTuneJob {
    rx: Receiver<FineTuneOutcome>,
    pub control: TrainControl,
    pub out: PathBuf,
}

/// The fine-tuning window's state.
#[derive(Default)]
pub struct FineTune {
    pub open: bool,
    pub job: Option<FineTuneJob>,
    pub outcome: Option<FineTuneOutcome>,
    /// How many corrected segments the last run found, in how many lessons.
    pub found: Option<String>,
    found_rx: Option<Receiver<String>>,
    /// Where the last finished run wrote its model.
    pub out: Option<PathBuf>,
}

/// A new folder under `root`, made now: `finetuned-1`, `finetuned-2`, ...
fn fresh_dir(root: &Path) -> std::io::Result<PathBuf> {
    for i in 1..10_000 {
        let dir = root.join(format!("finetuned-{i}"));
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    Err(std::io::Error::other("no free finetuned-N name"))
}

impl FineTuneJob {
    fn start(
        base: PathBuf,
        lessons: Vec<(LoadedLesson, Option<SubtitleTrack>)>,
        vocab: Arc<Vocabulary>,
        out: PathBuf,
        found: std::sync::mpsc::Sender<String>,
    ) -> Self {
        let (tx, rx) = channel();
        let control = TrainControl::default();
        let mut opts = FineTuneOptions::studio(out.clone());
        opts.control = Some(control.clone());
        let run = move || -> Result<FineTuneReport, TrainError> {
            let device = candle_core::Device::Cpu;
            let model = checkpoint::load_for(&base, &device, &vocab)?;
            let corrections = correction_examples(&lessons, &model, &vocab)
                .map_err(|e| TrainError::Data(e.to_string()))?;
            let mut what = format!(
                "{} corrected segment(s) in {} lesson(s)",
                corrections.examples.len(),
                corrections.lessons
            );
            if !corrections.skipped.is_empty() {
                what.push_str(&format!(
                    "; left out {} ({})",
                    corrections.skipped.len(),
                    corrections.skipped.join("; ")
                ));
            }
            let _ = found.send(what);
            fine_tune(&base, model, corrections.examples, &vocab, &opts)
        };
        let spawned = std::thread::Builder::new()
            .name("fine-tune".into())
            .spawn(move || {
                let outcome = match run() {
                    Ok(r) => FineTuneOutcome::Done(Box::new(r)),
                    Err(TrainError::Cancelled) => FineTuneOutcome::Cancelled,
                    Err(e) => FineTuneOutcome::Failed(e.to_string()),
                };
                let _ = tx.send(outcome);
            });
        if let Err(e) = spawned {
            let (tx, rx) = channel();
            let _ = tx.send(FineTuneOutcome::Failed(format!(
                "cannot start fine-tuning: {e}"
            )));
            return Self { rx, control, out };
        }
        Self { rx, control, out }
    }

    /// Batches done and in all.
    pub fn progress(&self) -> (usize, usize) {
        (
            self.control.done.load(Ordering::Relaxed),
            self.control.total.load(Ordering::Relaxed),
        )
    }

    pub fn cancel(&self) {
        self.control.cancel.store(true, Ordering::Relaxed);
    }
}

impl Studio {
    /// The lessons whose corrections train the model: this one (with its unsaved edits and
    /// cues) and the recent lessons that still open.
    fn correction_lessons(&mut self) -> Vec<(LoadedLesson, Option<SubtitleTrack>)> {
        let mut out = vec![(self.doc.loaded.clone(), self.doc.cues().cloned())];
        let current = std::path::absolute(self.doc.path()).ok();
        for p in self.recent.paths().to_vec() {
            if std::path::absolute(&p).ok() == current {
                continue;
            }
            match LoadedLesson::load(&p) {
                Ok(l) => out.push((l, None)),
                Err(e) => self
                    .notices
                    .warn(format!("fine-tuning leaves out a recent lesson: {e}")),
            }
        }
        out
    }

    /// Starts fine-tuning the model in use on the corrections, in the background.
    pub fn start_fine_tune(&mut self) {
        self.finetune.open = true;
        if self.finetune.job.is_some() {
            return;
        }
        let Some(base) = self.model_dir.clone() else {
            self.notices
                .warn("no model to fine-tune: start the studio with `--model DIR`");
            return;
        };
        let Some(root) = self.options.models_dir.clone() else {
            self.notices
                .warn("there is no folder for fine-tuned models (`--models-dir`)");
            return;
        };
        if let Err(e) = std::fs::create_dir_all(&root) {
            self.notices
                .error(format!("{}: cannot create the folder: {e}", root.display()));
            return;
        }
        // A finished run that was neither used nor discarded gives way to this one.
        if let Some(old) = self.finetune.out.take() {
            let _ = std::fs::remove_dir_all(old);
        }
        let out = match fresh_dir(&root) {
            Ok(d) => d,
            Err(e) => {
                self.notices.error(format!(
                    "{}: cannot make a model folder: {e}",
                    root.display()
                ));
                return;
            }
        };
        let lessons = self.correction_lessons();
        let (found_tx, found_rx) = channel();
        self.finetune.outcome = None;
        self.finetune.found = None;
        self.finetune.found_rx = Some(found_rx);
        self.finetune.job = Some(FineTuneJob::start(
            base,
            lessons,
            Arc::clone(&self.vocab),
            out,
            found_tx,
        ));
    }

    /// Takes in what the fine-tuning has finished (`block` waits for the end).
    pub fn poll_fine_tune(&mut self, block: bool) {
        if let Some(rx) = &self.finetune.found_rx
            && let Ok(found) = if block {
                rx.recv().map_err(|_| TryRecvError::Disconnected)
            } else {
                rx.try_recv()
            }
        {
            self.finetune.found = Some(found);
            self.finetune.found_rx = None;
        }
        let Some(job) = &self.finetune.job else {
            return;
        };
        let outcome = if block {
            job.rx.recv().ok()
        } else {
            match job.rx.try_recv() {
                Ok(o) => Some(o),
                Err(TryRecvError::Empty) => return,
                Err(TryRecvError::Disconnected) => None,
            }
        };
        let job = self.finetune.job.take();
        let outcome = outcome
            .unwrap_or_else(|| FineTuneOutcome::Failed("fine-tuning stopped unexpectedly".into()));
        if let Some(job) = job {
            if matches!(outcome, FineTuneOutcome::Done(_)) {
                self.finetune.out = Some(job.out);
            } else {
                // Nothing usable was written: leave no half-trained model behind.
                let _ = std::fs::remove_dir_all(&job.out);
            }
        }
        self.finetune.outcome = Some(outcome);
    }

    /// Switches to the fine-tuned model (only offered when it scores better).
    pub fn accept_fine_tune(&mut self) {
        let id = match &self.finetune.outcome {
            Some(FineTuneOutcome::Done(r)) if r.improved() => r.id.clone(),
            _ => return,
        };
        if let Some(dir) = self.finetune.out.take() {
            self.notices.info(format!(
                "now generating with the fine-tuned model {id} ({})",
                dir.display()
            ));
            self.set_model(dir);
        }
        self.finetune.outcome = None;
        self.finetune.open = false;
    }

    /// Throws the fine-tuned model away.
    pub fn discard_fine_tune(&mut self) {
        if let Some(FineTuneOutcome::Done(_)) = &self.finetune.outcome
            && let Some(dir) = self.finetune.out.take()
        {
            let _ = std::fs::remove_dir_all(dir);
        }
        self.finetune.outcome = None;
        self.finetune.open = false;
    }

    /// Uses the model in `dir` from now on.
    /// Uses the model in `dir` from now on, and remembers it in `models_dir` for the next
    /// start of the studio (unless `--model` names another).
    pub fn set_model(&mut self, dir: PathBuf) {
        self.model_summary = model_summary(&dir);
        if let Some(root) = &self.options.models_dir
            && let Err(e) = remember_model(root, &dir)
        {
            self.notices
                .warn(format!("the model in use is not remembered: {e}"));
        }
        self.model_dir = Some(dir);
    }
}

/// The file in the models folder that names the model the studio last switched to.
pub const IN_USE_FILE: &str = "in-use.txt";

fn remember_model(root: &Path, dir: &Path) -> Result<(), crate::fsutil::FileError> {
    std::fs::create_dir_all(root)
        .map_err(|e| crate::fsutil::FileError::new(root, "cannot create the folder", e))?;
    let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
    crate::fsutil::write_atomic(
        &root.join(IN_USE_FILE),
        format!("{}\n", dir.display()).as_bytes(),
        Default::default(),
    )
}

/// The model the studio last switched to, if its folder still holds a model.
pub fn remembered_model(root: &Path) -> Option<PathBuf> {
    let text = crate::fsutil::read_text(&root.join(IN_USE_FILE), crate::limits::CONFIG).ok()?;
    let dir = PathBuf::from(text.trim());
    dir.join("config.json").is_file().then_some(dir)
}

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
pub fn fine_tune_ui(studio: &mut Studio, ctx: &egui::Context) {
    if !studio.finetune.open {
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
            if let Some(found) = &studio.finetune.found {
                ui.label(found);
            }
            ui.separator();
            if let Some(job) = &studio.finetune.job {
                let (done, total) = job.progress();
                let fraction = if total > 0 { done as f32 / total as f32 } else { 0.0 };
                ui.add(
                    egui::ProgressBar::new(fraction)
                        .text(format!("training: batch {done} of {total}")),
                );
                if ui.button("Cancel").clicked() {
                    job.cancel();
                }
                ui.ctx().request_repaint();
                return;
            }
            let mut action = None;
            match &studio.finetune.outcome {
                None => {
                    if ui.button("Start").clicked() {
                        action = Some("start");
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
                                action = Some("accept");
                            }
                        } else {
                            ui.label(
                                RichText::new("Not better: the current model stays in use.")
                                    .color(ui.visuals().warn_fg_color),
                            );
                        }
                        if ui.button("Discard").clicked() {
                            action = Some("discard");
                        }
                    });
                }
                Some(FineTuneOutcome::Cancelled) => {
                    ui.label("Cancelled; the current model stays in use.");
                    if ui.button("Start again").clicked() {
                        action = Some("start");
                    }
                }
                Some(FineTuneOutcome::Failed(e)) => {
                    ui.label(RichText::new(e).color(ui.visuals().error_fg_color));
                    if ui.button("Start again").clicked() {
                        action = Some("start");
                    }
                }
            }
            match action {
                Some("start") => studio.start_fine_tune(),
                Some("accept") => studio.accept_fine_tune(),
                Some("discard") => studio.discard_fine_tune(),
                _ => {}
            }
        });
    if !open {
        if let Some(job) = &studio.finetune.job {
            job.cancel();
        }
        studio.finetune.open = false;
    }
}
