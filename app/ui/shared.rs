//! What the studio's panels share: the outbox they push commands and file dialogs into,
//! the view options the View menu toggles, and small widgets.

use std::path::{Path, PathBuf};

use crate::session::Command;

/// The file dialogs the studio asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pick {
    OpenLesson,
    SaveLessonAs,
    NewFromVideo,
    ImportEpic,
    ImportYouCook,
    ExportStepsCsv,
    ExportStepsJson,
    ExportPlanCsv,
    /// A folder for the plan as ROS 2 plays it (JointTrajectory YAML/JSON, MCAP) and CSV.
    ExportPlanRobot,
    WhisperFolder,
}

/// Answers a file dialog: the path chosen, or None when cancelled.
pub type Picker = Box<dyn FnMut(Pick, &Path) -> Option<PathBuf>>;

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
    /// Teacher mode: the right panel shows the teacher's tools and the timeline the cues.
    pub teacher_mode: bool,
}

impl Default for ViewOptions {
    fn default() -> Self {
        Self {
            show_subtitles: true,
            show_help: false,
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

/// `m:ss.cc`.
pub fn clock_text(secs: f64) -> String {
    let secs = secs.max(0.0);
    let m = (secs / 60.0).floor();
    format!("{}:{:05.2}", m as u64, secs - m * 60.0)
}
