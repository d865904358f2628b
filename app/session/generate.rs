//! Generating steps with the model in the background, with progress and cancel: the
//! model loaded, then [`lesson_gen::generate_lesson`] (the one orchestration `sous generate`
//! uses too) on a snapshot of the lesson.

use std::path::PathBuf;
use std::sync::Arc;

use super::job::{Handle, Job};
use crate::lesson::{LoadedLesson, StepEntry};
use crate::media::subtitles::SubtitleTrack;
use crate::model::checkpoint;
use crate::model::lesson_gen::{
    self, Ended, GenerateError, Keep, LessonEvent, LessonRequest, Streams, TaskKnowledge,
};
use crate::steps::Vocabulary;

/// What a generation job reports.
#[derive(Debug)]
pub enum GenMessage {
    /// New steps for a segment.
    Segment { index: usize, steps: Vec<StepEntry> },
    /// The model cannot run as trained and the dictionary parser writes the steps (why, and
    /// how to install what is missing).
    Fallback(String),
    /// A segment kept because a person wrote or edited its steps.
    Kept { index: usize },
    /// How it ended.
    Ended(Result<Ended, String>),
}

/// What to generate.
pub struct GenRequest {
    pub model_dir: PathBuf,
    /// A snapshot of the lesson, with its cues as they are being edited.
    pub lesson: LoadedLesson,
    pub cues: Option<SubtitleTrack>,
    pub segments: Vec<usize>,
    pub keep: Keep,
    pub streams: Streams,
}

/// A running generation.
pub struct GenJob {
    pub job: Job<GenMessage>,
    pub kept: usize,
    pub generated: usize,
}

impl GenJob {
    pub fn start(request: GenRequest, vocab: Arc<Vocabulary>) -> Self {
        let job = Job::spawn("generation", move |h: &Handle<GenMessage>| {
            let ended = run(&request, &vocab, h).map_err(|e| e.to_string());
            h.send(GenMessage::Ended(ended));
        });
        Self {
            job,
            kept: 0,
            generated: 0,
        }
    }
}

fn run(
    request: &GenRequest,
    vocab: &Vocabulary,
    h: &Handle<GenMessage>,
) -> Result<Ended, GenerateError> {
    let total = request.segments.len() + 2;
    h.progress(0, total, "loading the model");
    let device = candle_core::Device::Cpu;
    let model = checkpoint::load_for(&request.model_dir, &device, vocab)
        .map_err(|e| GenerateError(e.to_string()))?;
    if h.cancelled() {
        return Ok(Ended::Cancelled);
    }
    let subtitles = request.lesson.segment_subtitles_from(request.cues.as_ref());
    let lesson_request = LessonRequest {
        lesson: &request.lesson,
        subtitles: &subtitles,
        segments: Some(&request.segments),
        keep: request.keep,
        streams: request.streams,
        features: None,
        task_knowledge: TaskKnowledge::LessonScene,
        skill_verbs: None,
        beam: 1,
        alternatives: lesson_gen::DEFAULT_ALTERNATIVES,
    };
    lesson_gen::generate_lesson(&model, vocab, &device, &lesson_request, &mut |event| {
        let sent = match event {
            LessonEvent::Stage { done, what, .. } => {
                h.progress(done + 1, total, what);
                true
            }
            LessonEvent::Fallback { why } => h.send(GenMessage::Fallback(why)),
            LessonEvent::Segment { index, steps, by } => h.send(GenMessage::Segment {
                index,
                steps: lesson_gen::generated_entries(&steps, &by),
            }),
            LessonEvent::Kept { index } => h.send(GenMessage::Kept { index }),
        };
        sent && !h.cancelled()
    })
}
