//! "Fine-tune on my corrections": the segments a demonstrator wrote or edited train the
//! model in the background; the old and the new model are scored on held-out corrections and
//! the studio switches only when the user accepts a better model.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;

use super::Session;
use super::job::{Event, Handle, Job, Wait};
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

/// What the fine-tuning job sends.
enum FineTuneMessage {
    /// How many corrected segments were found, in how many lessons.
    Found(String),
    Outcome(FineTuneOutcome),
}

/// A running fine-tuning.
pub struct FineTuneJob {
    job: Job<FineTuneMessage>,
    pub control: TrainControl,
    pub out: PathBuf,
}

/// The fine-tuning dialog's state.
#[derive(Default)]
pub struct FineTune {
    /// The dialog is shown.
    pub open: bool,
    pub job: Option<FineTuneJob>,
    pub outcome: Option<FineTuneOutcome>,
    /// How many corrected segments the last run found, in how many lessons.
    pub found: Option<String>,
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
    ) -> Self {
        let control = TrainControl::default();
        let mut opts = FineTuneOptions::studio(out.clone());
        opts.control = Some(control.clone());
        let job = Job::spawn("fine-tuning", move |h: &Handle<FineTuneMessage>| {
            let run = || -> Result<FineTuneReport, TrainError> {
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
                h.send(FineTuneMessage::Found(what));
                fine_tune(&base, model, corrections.examples, &vocab, &opts)
            };
            let outcome = match run() {
                Ok(r) => FineTuneOutcome::Done(Box::new(r)),
                Err(TrainError::Cancelled) => FineTuneOutcome::Cancelled,
                Err(e) => FineTuneOutcome::Failed(e.to_string()),
            };
            h.send(FineTuneMessage::Outcome(outcome));
        });
        Self { job, control, out }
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

impl Session {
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
        self.finetune.outcome = None;
        self.finetune.found = None;
        self.finetune.job = Some(FineTuneJob::start(
            base,
            lessons,
            Arc::clone(&self.vocab),
            out,
        ));
    }

    /// Takes in what the fine-tuning has finished (`Wait::UntilDone` waits for the end).
    pub fn poll_fine_tune(&mut self, wait: Wait) {
        let Some(job) = &mut self.finetune.job else {
            return;
        };
        let mut outcome = None;
        for event in job.job.poll(wait) {
            match event {
                Event::Message(FineTuneMessage::Found(found)) => self.finetune.found = Some(found),
                Event::Message(FineTuneMessage::Outcome(o)) => outcome = Some(o),
                Event::Done => {}
                Event::Lost(why) => outcome = Some(FineTuneOutcome::Failed(why)),
            }
        }
        if outcome.is_none() && !job.job.has_ended() {
            return;
        }
        let outcome = outcome
            .unwrap_or_else(|| FineTuneOutcome::Failed("fine-tuning stopped unexpectedly".into()));
        if let Some(job) = self.finetune.job.take() {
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
        self.unsure_below = super::unsure_below_for(&dir);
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
