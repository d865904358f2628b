//! Everything a person can do in the studio, as plain values: panels and keys push
//! [`Command`]s, the frame hands them to [`super::Session::apply`] once.

use std::path::PathBuf;

use super::rehearsal::Scope;
use crate::data::Annotations;
use crate::model::lesson_gen::Streams;

/// The forms the steps are exported in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepsFormat {
    /// Every column of EPIC-100's annotation files, then sous's own.
    EpicCsv,
    Json,
}

/// The forms the preview's plan is exported in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanFormat {
    /// The joint trajectory as one CSV file.
    Csv,
    /// A folder for the robot: ROS 2 JointTrajectory (YAML, JSON), MCAP and CSV.
    Robot,
    /// The same folder, of the selected segment's plan only (as the preview plays it).
    RobotSegment,
}

/// A span on the timeline whose edges can be dragged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Span {
    Segment(usize),
    Cue(usize),
}

/// Which edge of a span.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    Start,
    End,
}

/// One step of dragging an edge: one undo step from `Begin` to `End`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EdgeDrag {
    Begin {
        span: Span,
        edge: Edge,
    },
    /// The edge is at `secs` (snapped to a frame, kept inside its neighbours).
    Move {
        span: Span,
        edge: Edge,
        secs: f64,
    },
    End {
        span: Span,
    },
}

/// What the studio is asked to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    // ---- files
    Open(PathBuf),
    Save,
    SaveAs(PathBuf),
    /// A new lesson of a video, in a folder of its own made in `folder` (named after the
    /// video), with the video and its subtitles copied in; opened at once.
    NewLesson {
        video: PathBuf,
        folder: PathBuf,
    },
    /// The lesson's scene becomes this file (an undoable edit).
    UseSceneFile(PathBuf),
    /// The lesson's scene becomes the bundled scene of this name (`kitchen`).
    UseBundledScene(String),
    Import(PathBuf, Annotations),
    ExportSteps(PathBuf, StepsFormat),
    ExportPlan(PathBuf, PlanFormat),
    /// Moves the scene's tagged objects to where a photo of the workbench shows them (the
    /// camera in `PHOTO.camera.json` or `camera.json` beside it): a new scene beside the
    /// lesson, made the lesson's scene in one undoable edit.
    LocateObjects(PathBuf),
    /// Closes the window of what the photo showed.
    CloseLocated,
    /// A file dropped on the window (see [`super::Session::open_dropped`]).
    Dropped(PathBuf),
    /// The answer to "this lesson names files outside its folder": open it or not.
    AnswerOutside(bool),
    RestoreAutosave,
    DiscardAutosave,
    // ---- history
    Undo,
    Redo,
    // ---- segments
    AddSegment,
    SplitSegment,
    MergeSegment,
    DeleteSegment,
    Select(usize),
    /// The next segment (wrapping), the playhead at its start.
    SelectNext,
    SelectPrevious,
    SetCaption {
        segment: usize,
        caption: Option<String>,
    },
    DragEdge(EdgeDrag),
    /// The selected segment's start and end, typed (seconds; snapped to frames).
    SetSegmentSpan {
        segment: usize,
        start: f64,
        end: f64,
    },
    /// The selected segment's start or end moved to the playhead.
    EdgeToPlayhead(Edge),
    /// The selected segment's start or end moved by whole frames (negative: earlier).
    NudgeEdge {
        edge: Edge,
        frames: i32,
    },
    // ---- steps
    SetStep {
        segment: usize,
        index: usize,
        text: String,
    },
    AddStep {
        segment: usize,
        text: String,
    },
    /// Signs the person's step changes with this name (Edit > Preferences; `None`: their
    /// login name).
    SetAuthor(Option<String>),
    /// Puts the step's alternative `alternative` in its place (the step becomes one of its
    /// alternatives).
    ChooseAlternative {
        segment: usize,
        index: usize,
        alternative: usize,
    },
    DeleteStep {
        segment: usize,
        index: usize,
    },
    /// All the steps of a segment, typed (`pour milk bowl, put bowl`): a step that stays as
    /// it was keeps its provenance.
    SetSteps {
        segment: usize,
        steps: Vec<String>,
    },
    /// Moves a step to position `to` (before the step now there).
    MoveStep {
        segment: usize,
        from: usize,
        to: usize,
    },
    // ---- playback
    SetPlaying(bool),
    TogglePlaying,
    /// L: play, or faster while playing.
    Faster,
    /// J: slower while fast, else two seconds back.
    Slower,
    /// Frames forward (positive) or back, pausing.
    StepFrames(i32),
    Seek(f64),
    SetSpeed(f64),
    SeekSegmentStart,
    SeekSegmentEnd,
    /// Plays the selected segment from its start and stops at its end.
    PlaySegment,
    /// Plays the selected segment over and over; again to stop.
    LoopSegment,
    /// The video could not be decoded for display (the message, naming the file).
    VideoFailed(String),
    // ---- the arm preview
    SetScope(Scope),
    TogglePreviewPlaying,
    PreviewSeek(f64),
    PreviewSpeed(f64),
    // ---- the model
    Generate {
        segment: Option<usize>,
        streams: Streams,
    },
    CancelGeneration,
    SetModel(PathBuf),
    // ---- teacher mode
    StartRecording,
    StopRecording,
    Retake,
    AddCue,
    SplitCue,
    DeleteCue,
    SelectCue(usize),
    SetCueText {
        index: usize,
        text: String,
    },
    SegmentsFromCues,
    Transcribe,
    /// Stops the running transcription (the cues stay as they are).
    CancelTranscription,
    SetWhisperDir(PathBuf),
    // ---- fine-tuning
    OpenFineTune,
    /// Closes the dialog, stopping a run.
    CloseFineTune,
    StartFineTune,
    CancelFineTune,
    AcceptFineTune,
    DiscardFineTune,
    // ---- messages
    DismissNotice(usize),
}
