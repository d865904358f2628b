//! Generating steps with the model off the UI thread, with progress and cancel.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError, channel};

use crate::lesson::{LoadedLesson, StepEntry};
use crate::media::subtitles::SubtitleTrack;
use crate::model::lesson_gen::{
    GenerateError, Generator, Streams, extract_stream_features, generated_entries,
    has_person_steps, lesson_scene, task_knowledge,
};
use crate::model::{DecodeOptions, checkpoint};
use crate::steps::Vocabulary;

/// What a generation job reports.
#[derive(Debug)]
pub enum GenMessage {
    /// `done` of `total` units of work, and what is being done.
    Progress {
        done: usize,
        total: usize,
        what: String,
    },
    /// New steps for a segment.
    Segment {
        index: usize,
        steps: Vec<StepEntry>,
    },
    /// A segment kept because a person wrote or edited its steps.
    Kept {
        index: usize,
    },
    Finished,
    Cancelled,
    Failed(String),
}

/// A running generation.
pub struct GenJob {
    rx: Receiver<GenMessage>,
    cancel: Arc<AtomicBool>,
    pub progress: (usize, usize, String),
    pub kept: usize,
    pub generated: usize,
}

impl GenJob {
    /// Starts generating the steps of `segments` of `lesson` (a snapshot, with its cues as
    /// they are being edited) with the model in `model_dir`, reading `streams`. Segments with
    /// a person's steps are kept unless `overwrite`.
    pub fn start(
        model_dir: PathBuf,
        lesson: LoadedLesson,
        cues: Option<SubtitleTrack>,
        segments: Vec<usize>,
        overwrite: bool,
        streams: Streams,
        vocab: Arc<Vocabulary>,
    ) -> Self {
        let (tx, rx) = channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let stop = Arc::clone(&cancel);
        let total = segments.len() + 2;
        let worker = tx.clone();
        let run = move || -> Result<bool, GenerateError> {
            let progress = |done, what: &str| {
                let _ = worker.send(GenMessage::Progress {
                    done,
                    total,
                    what: what.to_string(),
                });
            };
            progress(0, "loading the model");
            let device = candle_core::Device::Cpu;
            let model = checkpoint::load_for(&model_dir, &device, &vocab)
                .map_err(|e| GenerateError(e.to_string()))?;
            if stop.load(Ordering::Relaxed) {
                return Ok(false);
            }
            progress(1, "extracting features");
            let subtitles = lesson.segment_subtitles_from(cues.as_ref());
            let features = extract_stream_features(&lesson, &model, &subtitles, streams)?;
            let allowed = lesson_scene(&lesson)
                .map(|p| task_knowledge(&p, &vocab, &model.vocab.actions))
                .transpose()?;
            let opts = DecodeOptions::within(&vocab, &model.vocab.actions, allowed);
            for (k, &i) in segments.iter().enumerate() {
                if stop.load(Ordering::Relaxed) {
                    return Ok(false);
                }
                progress(2 + k, &format!("segment {}", i + 1));
                let Some(segment) = lesson.lesson.segments.get(i) else {
                    continue;
                };
                if !overwrite && has_person_steps(&segment.steps) {
                    let _ = worker.send(GenMessage::Kept { index: i });
                    continue;
                }
                let generator = Generator {
                    model: &model,
                    vocab: &vocab,
                    opts: &opts,
                    device: &device,
                    source: &lesson.path,
                };
                let steps =
                    generator.segment(i, subtitles.get(i).cloned().flatten(), features.get(i))?;
                let _ = worker.send(GenMessage::Segment {
                    index: i,
                    steps: generated_entries(&steps, &model),
                });
            }
            progress(total, "done");
            Ok(true)
        };
        let spawned = std::thread::Builder::new()
            .name("generate".into())
            .spawn(move || {
                let message = match run() {
                    Ok(true) => GenMessage::Finished,
                    Ok(false) => GenMessage::Cancelled,
                    Err(e) => GenMessage::Failed(e.to_string()),
                };
                let _ = tx.send(message);
            });
        if let Err(e) = spawned {
            let (tx, rx2) = channel();
            let _ = tx.send(GenMessage::Failed(format!("cannot start generating: {e}")));
            return Self {
                rx: rx2,
                cancel,
                progress: (0, total, String::new()),
                kept: 0,
                generated: 0,
            };
        }
        Self {
            rx,
            cancel,
            progress: (0, total, "starting".into()),
            kept: 0,
            generated: 0,
        }
    }

    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// The messages that arrived since the last call.
    pub fn poll(&mut self) -> Vec<GenMessage> {
        let mut out = Vec::new();
        loop {
            match self.rx.try_recv() {
                Ok(GenMessage::Progress { done, total, what }) => {
                    self.progress = (done, total, what);
                }
                Ok(m) => out.push(m),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    out.push(GenMessage::Failed(
                        "the generation stopped unexpectedly".into(),
                    ));
                    break;
                }
            }
        }
        out
    }

    /// Blocks until the next message that is not progress (tests and screenshots).
    pub fn wait_message(&mut self) -> Option<GenMessage> {
        loop {
            match self.rx.recv() {
                Ok(GenMessage::Progress { done, total, what }) => {
                    self.progress = (done, total, what);
                }
                Ok(m) => return Some(m),
                Err(_) => return None,
            }
        }
    }
}
