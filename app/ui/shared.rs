//! What the studio's panels share: the outbox they push commands and file dialogs into,
//! the view options the View menu toggles, and small widgets.

use std::path::{Path, PathBuf};

use crate::session::Command;
pub use crate::session::clock::{clock_text, parse_clock};

/// The file dialogs the studio asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pick {
    OpenLesson,
    SaveLessonAs,
    NewFromVideo,
    /// Where File > New lesson's folder goes (a folder named after the video is made in it).
    NewLessonFolder,
    /// A scene file to be the lesson's workbench.
    SceneFile,
    ImportEpic,
    ImportYouCook,
    ExportStepsCsv,
    ExportStepsJson,
    ExportPlanCsv,
    /// A folder for the plan as ROS 2 plays it (JointTrajectory YAML/JSON, MCAP) and CSV.
    ExportPlanRobot,
    /// The same, of the selected segment only.
    ExportSegmentRobot,
    WhisperFolder,
    /// A photo of the workbench to locate the scene's tagged objects in.
    LocatePhoto,
}

impl Pick {
    /// The dialog's title.
    pub fn title(self) -> &'static str {
        match self {
            Pick::OpenLesson => "Open a lesson",
            Pick::SaveLessonAs => "Save the lesson as",
            Pick::NewFromVideo => "New lesson from a video",
            Pick::NewLessonFolder => {
                "Where the new lesson goes (a folder named after the video is made in it)"
            }
            Pick::SceneFile => "The lesson's scene (sous.scene/1)",
            Pick::ImportEpic => "Import EPIC-KITCHENS segments (CSV)",
            Pick::ImportYouCook => "Import YouCookII segments (JSON)",
            Pick::ExportStepsCsv => "Export the steps (CSV)",
            Pick::ExportStepsJson => "Export the steps (JSON)",
            Pick::ExportPlanCsv => "Export the joint trajectory (CSV)",
            Pick::ExportPlanRobot => {
                "A folder for the whole lesson's trajectory (ROS 2 JointTrajectory, MCAP, CSV)"
            }
            Pick::ExportSegmentRobot => {
                "A folder for the selected segment's trajectory (ROS 2 JointTrajectory, MCAP, CSV)"
            }
            Pick::WhisperFolder => {
                "A folder with Whisper's config.json, model.safetensors and tokenizer.json"
            }
            Pick::LocatePhoto => "A photo of the workbench (its camera in PHOTO.camera.json)",
        }
    }

    /// What the dialog asks for.
    pub fn wants(self) -> Wants {
        match self {
            Pick::OpenLesson
            | Pick::NewFromVideo
            | Pick::ImportEpic
            | Pick::ImportYouCook
            | Pick::LocatePhoto
            | Pick::SceneFile => Wants::File,
            Pick::SaveLessonAs
            | Pick::ExportStepsCsv
            | Pick::ExportStepsJson
            | Pick::ExportPlanCsv => Wants::NewFile,
            Pick::ExportPlanRobot
            | Pick::ExportSegmentRobot
            | Pick::WhisperFolder
            | Pick::NewLessonFolder => Wants::Folder,
        }
    }

    /// The file name offered when saving.
    pub fn file_name(self) -> Option<&'static str> {
        match self {
            Pick::SaveLessonAs => Some("lesson.json"),
            Pick::ExportStepsCsv => Some("steps.csv"),
            Pick::ExportStepsJson => Some("steps.json"),
            Pick::ExportPlanCsv => Some("trajectory.csv"),
            _ => None,
        }
    }

    /// The extensions of the files it lists (none: any).
    pub fn extensions(self) -> &'static [&'static str] {
        match self {
            Pick::OpenLesson | Pick::SaveLessonAs | Pick::ImportYouCook | Pick::SceneFile => {
                &["json"]
            }
            Pick::NewFromVideo => &crate::session::files::VIDEO_EXTENSIONS,
            Pick::ImportEpic | Pick::ExportStepsCsv | Pick::ExportPlanCsv => &["csv"],
            Pick::ExportStepsJson => &["json"],
            Pick::LocatePhoto => &["png", "jpg", "jpeg"],
            Pick::ExportPlanRobot
            | Pick::ExportSegmentRobot
            | Pick::WhisperFolder
            | Pick::NewLessonFolder => &[],
        }
    }
}

/// An existing file, a file to write, or a folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wants {
    File,
    NewFile,
    Folder,
}

/// What a file dialog gave.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Picked {
    Chosen(PathBuf),
    Cancelled,
    /// No dialog could be shown (no desktop portal and no zenity): the studio shows its own.
    NoDialog,
}

/// Answers a file dialog.
pub type Picker = Box<dyn FnMut(Pick, &Path) -> Picked>;

/// What the panels of one frame ask for, applied once when the frame is drawn.
#[derive(Debug, Default)]
pub struct Outbox {
    pub commands: Vec<Command>,
    pub picks: Vec<Pick>,
}

impl Outbox {
    pub fn push(&mut self, command: Command) {
        self.commands.push(command);
    }

    /// Asks for a file dialog; the path chosen becomes a command.
    pub fn pick(&mut self, pick: Pick) {
        self.picks.push(pick);
    }
}

/// How the studio is shown (the View menu and F1), beside the session.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    pub show_subtitles: bool,
    pub show_help: bool,
    /// Help > About.
    pub show_about: bool,
    /// Edit > Preferences is open, with the name being typed.
    pub preferences: Option<String>,
    /// File > Quit was chosen (the studio asks about unsaved edits first).
    pub quit: bool,
    /// Teacher mode: the right panel shows the teacher's tools and the timeline the cues.
    pub teacher_mode: bool,
}

impl Default for ViewOptions {
    fn default() -> Self {
        Self {
            show_subtitles: true,
            show_help: false,
            show_about: false,
            preferences: None,
            quit: false,
            teacher_mode: false,
        }
    }
}

/// Gives a combo box an accessible name (screen readers, UI tests) beside its shown value.
pub fn name_combo(response: &egui::Response, name: &str, value: &str) {
    response.widget_info(|| {
        let mut info = egui::WidgetInfo::new(egui::Role::ComboBox);
        info.label = Some(name.to_string());
        info.current_text_value = Some(value.to_string());
        info
    });
}
