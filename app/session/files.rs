//! The session's files: save, save as, the autosave, a new lesson from a video, segments
//! imported from annotations, steps and the plan exported.

use std::path::Path;

use super::document::When;
use super::{Session, StepsFormat};
use crate::data::{Annotations, segments_of_video};
use crate::lesson::export;

impl Session {
    // ---- files -------------------------------------------------------------------------

    pub fn save(&mut self) {
        match self.doc.save() {
            Ok(None) => self
                .notices
                .info(format!("saved {}", self.doc.path().display())),
            Ok(Some(other)) => self.notices.warn(format!(
                "saved {}; another program had changed it since it was opened, and its version is kept as {}",
                self.doc.path().display(),
                other.display()
            )),
            Err(e) => self.notices.error(format!("not saved: {e}")),
        }
    }

    pub fn save_as(&mut self, path: &Path) {
        match self.doc.save_as(path) {
            Ok(_) => {
                // Files the lesson named before it moved stay the user's choice.
                crate::lesson::trust::allow_its_files(
                    self.options.settings_file.as_deref(),
                    &self.doc.loaded,
                );
                self.recent.add(path);
                self.notices.info(format!("saved {}", path.display()));
            }
            Err(e) => self.notices.error(format!("not saved: {e}")),
        }
    }

    /// Writes the autosave now (before anything risky). Failures are messages.
    pub fn autosave_now(&mut self) {
        // An earlier session's autosave on offer is kept until the user chooses.
        if self.pending_restore.is_some() {
            return;
        }
        if let Err(e) = self.doc.autosave(When::Now) {
            self.notices.error(format!("autosave failed: {e}"));
        }
    }

    /// A new lesson of `video` in a folder of its own, `FOLDER/STEM/` (`STEM-2`, ... when that
    /// is taken by something that is not its lesson), laid out as every command expects:
    /// `lesson.json`, the video, and subtitles found beside the video (`STEM.srt` or
    /// `STEM.vtt`), and the scene the studio previews lessons without one in (the bundled
    /// kitchen, named `sous:kitchen`). Opened at once; a lesson already made there is
    /// opened instead.
    pub fn new_lesson(&mut self, video: &Path, folder: &Path) {
        let dir = crate::lesson::new::lesson_folder_for(video, folder);
        let scene = self.options.default_scene.as_deref().map(|s| {
            crate::paths::bundled_reference(s).unwrap_or_else(|| {
                crate::paths::relative_to(s, &dir)
                    .to_string_lossy()
                    .replace('\\', "/")
            })
        });
        match crate::lesson::new::make_lesson_folder(video, &dir, scene.as_deref()) {
            Ok(made) if made.existed => {
                self.notices.warn(format!(
                    "{} exists: opened it instead of making a new lesson",
                    made.lesson.display()
                ));
                self.open_path(&made.lesson);
            }
            Ok(made) => {
                self.open_path(&made.lesson);
                let name = |p: &Path| {
                    p.file_name()
                        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
                };
                self.notices.info(format!(
                    "made the lesson {} in the folder {} with {}",
                    name(&dir),
                    name(folder),
                    made.copied.join(" and ")
                ));
            }
            Err(e) => self.notices.error(format!("cannot make the lesson: {e}")),
        }
    }

    /// The lesson's scene becomes the scene file at `path`, as an undoable edit: named as
    /// `sous:NAME` when it is one of sous's own, else relative to the lesson (and allowed,
    /// since the user chose it).
    pub fn use_scene_file(&mut self, path: &Path) {
        if let Err(e) = crate::scene::Scene::load(path, &self.vocab) {
            self.notices.error(format!("cannot use the scene: {e}"));
            return;
        }
        let written = match crate::paths::bundled_reference(path) {
            Some(named) => named,
            None => {
                let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
                crate::lesson::trust::allow(
                    self.options.settings_file.as_deref(),
                    self.doc.path(),
                    std::slice::from_ref(&absolute),
                );
                crate::paths::relative_to(&absolute, &self.doc.loaded.dir())
                    .to_string_lossy()
                    .replace('\\', "/")
            }
        };
        self.set_scene(written, &path.display().to_string());
    }

    /// The lesson's scene becomes the bundled scene `name`, as an undoable edit.
    pub fn use_bundled_scene(&mut self, name: &str) {
        if crate::paths::bundled_scene(name).is_none() {
            self.notices.error(format!("sous ships no scene '{name}'"));
            return;
        }
        let named = format!("{}{name}", crate::paths::BUNDLED_SCENE_PREFIX);
        self.set_scene(named.clone(), &format!("the bundled {name} ({named})"));
    }

    fn set_scene(&mut self, written: String, said: &str) {
        self.edit("choose the scene", |l| l.scene = Some(written));
        self.attach_workbench();
        if self.workbench.is_some() {
            self.notices.info(format!("scene: {said}"));
        }
    }

    /// A file dropped on the window: a lesson (its file or folder) opens, a video becomes a
    /// new lesson, subtitles become the lesson's, EPIC-KITCHENS CSV or YouCookII JSON
    /// annotations are imported. Anything else is a message naming the file.
    pub fn open_dropped(&mut self, path: &Path) {
        match dropped_kind(path) {
            Some(Dropped::Lesson) => self.open_path(path),
            Some(Dropped::Video) => {
                // No one to ask where: the lesson's folder is made beside the video (the
                // studio asks before it sends a dropped video here).
                let beside = crate::paths::folder_of(path).to_path_buf();
                self.new_lesson(path, &beside)
            }
            Some(Dropped::Subtitles) => self.use_subtitles(path),
            Some(Dropped::Annotations(format)) => self.import_segments(path, format),
            None => self.notices.error(format!(
                "cannot open {}: drop a lesson (lesson.json or its folder), a video ({}), \
                 subtitles (.srt, .vtt) or annotations (EPIC-KITCHENS .csv, YouCookII .json)",
                path.display(),
                VIDEO_EXTENSIONS.join(", ")
            )),
        }
    }

    /// The lesson's subtitles become the file at `path`, as an undoable edit.
    pub fn use_subtitles(&mut self, path: &Path) {
        let track = match crate::media::subtitles::read(path) {
            Ok(t) => t,
            Err(e) => {
                self.notices.error(format!("cannot use the subtitles: {e}"));
                return;
            }
        };
        let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        let name = super::document::relative_to(&absolute, &self.doc.loaded.dir());
        let n = track.cues().len();
        self.doc
            .use_subtitles(name.to_string_lossy().into_owned(), absolute, track);
        self.teacher.selected_cue = None;
        self.notices
            .info(format!("subtitles: {} ({n} cues)", path.display()));
    }

    /// Imports the segments of this lesson's video from annotations (EPIC CSV, sous's own
    /// EPIC CSV export, or YouCookII JSON), appended as an undoable edit.
    pub fn import_segments(&mut self, path: &Path, format: Annotations) {
        let video_stem = self.doc.lesson().video_stem();
        let wanted = video_stem.as_deref();
        let video = self
            .video
            .as_ref()
            .map(|v| (v.probe.frames, v.probe.duration_secs));
        let imported = segments_of_video(path, format, &self.vocab, wanted, video);
        let (id, segments) = match imported {
            Ok(found) => found,
            Err(e) => {
                self.notices.error(format!("cannot import: {e}"));
                return;
            }
        };
        let n = segments.len();
        self.edit("import segments", |l| {
            l.segments.extend(segments);
            l.segments
                .sort_by(|a, b| a.start_secs.total_cmp(&b.start_secs));
        });
        self.clamp_selection();
        self.notices.info(format!(
            "imported {n} segment(s) of video {id} from {}",
            path.display()
        ));
    }

    pub fn export_steps(&mut self, path: &Path, format: StepsFormat) {
        let lesson = self.doc.lesson();
        let video_id = lesson
            .video_stem()
            .unwrap_or_else(|| self.doc.loaded.name());
        let fps = self
            .video
            .as_ref()
            .map(|v| v.probe.fps)
            .filter(|f| f.is_finite() && *f > 0.0)
            .unwrap_or(export::DEFAULT_FPS);
        let text = match format {
            StepsFormat::Json => export::steps_json(lesson, &self.vocab),
            StepsFormat::EpicCsv => {
                let subtitles = self.doc.loaded.segment_subtitles_from(self.doc.cues());
                export::steps_csv(lesson, &subtitles, &video_id, fps, &self.vocab)
            }
        }
        .map_err(|e| e.to_string());
        self.write_export(path, text);
    }

    /// The joint trajectory of the whole lesson as CSV.
    pub fn export_plan(&mut self, path: &Path) {
        let text = self.lesson_plan().map(|p| p.to_csv());
        self.write_export(path, text);
    }

    /// The plan of the whole lesson, from the kitchen as the scene has it (as `sous plan
    /// --lesson` makes it): what an export holds unless the user picks one segment.
    fn lesson_plan(&self) -> Result<crate::motion::planner::Plan, String> {
        let wb = self.workbench.as_ref().ok_or_else(|| {
            "there is no plan to export: the lesson names no scene (choose one in the Scene menu)"
                .to_string()
        })?;
        let steps: Vec<String> = (self.doc.lesson().segments.iter())
            .map(crate::lesson::Segment::steps_text)
            .filter(|s| !s.is_empty())
            .collect();
        if steps.is_empty() {
            return Err("there is no plan to export: the lesson has no steps".into());
        }
        wb.plan(&steps.join(", "), None, Default::default())
            .map_err(|e| format!("the lesson cannot be planned: {e}"))
    }

    /// A plan for the robot: `trajectory.csv`, `joint_trajectory.yaml` and `.json`
    /// (trajectory_msgs/msg/JointTrajectory) and `trajectory.mcap`, in `dir`: of the whole
    /// lesson, or with `segment` of the selected segment as the preview planned it.
    pub fn export_plan_for_robot(&mut self, dir: &Path, segment: bool) {
        let (plan, what) = if segment {
            match (&self.rehearsal.plan, self.rehearsal.scope, self.selected) {
                (Some(plan), super::rehearsal::Scope::Segment, Some(i)) => (
                    Ok(plan.clone()),
                    format!("segment {} of {}", i + 1, self.doc.lesson().segments.len()),
                ),
                _ => (
                    Err("there is no segment plan to export: select a segment and preview it (the preview's segment view)".to_string()),
                    String::new(),
                ),
            }
        } else {
            (self.lesson_plan(), "the whole lesson".to_string())
        };
        let plan = match plan {
            Ok(p) => p,
            Err(e) => {
                self.notices
                    .error(format!("{}: not exported: {e}", dir.display()));
                return;
            }
        };
        let frame = if plan.frame_id.is_empty() {
            self.workbench
                .as_ref()
                .map(|w| w.root_frame())
                .unwrap_or_default()
        } else {
            plan.frame_id.clone()
        };
        match crate::motion::ros::export(&plan, &frame, dir) {
            Ok(done) => self.notices.info(format!(
                "exported the plan of {what} ({:.1} s, {} trajectory points, {} gripper commands) into {}",
                plan.duration_secs(),
                done.points,
                done.gripper_commands,
                dir.display()
            )),
            Err(e) => self
                .notices
                .error(format!("{}: not exported: {e}", dir.display())),
        }
    }

    fn write_export(&mut self, path: &Path, text: Result<String, String>) {
        let result = text.and_then(|t| {
            crate::fsutil::write_atomic(path, t.as_bytes(), Default::default())
                .map_err(|e| e.to_string())
        });
        match result {
            Ok(()) => self.notices.info(format!("exported {}", path.display())),
            Err(e) => self
                .notices
                .error(format!("{}: not exported: {e}", path.display())),
        }
    }
}

/// The video files the studio opens.
pub const VIDEO_EXTENSIONS: [&str; 5] = ["mp4", "mkv", "webm", "mov", "avi"];

/// What a dropped file is taken for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dropped {
    Lesson,
    Video,
    Subtitles,
    Annotations(Annotations),
}

/// What a dropped file is, by its name (and, for JSON, whether it is YouCookII's).
pub fn dropped_kind(path: &Path) -> Option<Dropped> {
    if path.is_dir() {
        return path
            .join("lesson.json")
            .is_file()
            .then_some(Dropped::Lesson);
    }
    let ext = path.extension()?.to_string_lossy().to_lowercase();
    Some(match ext.as_str() {
        "srt" | "vtt" => Dropped::Subtitles,
        "csv" => Dropped::Annotations(Annotations::EpicCsv),
        "json" if is_youcook(path) => Dropped::Annotations(Annotations::YouCookJson),
        "json" => Dropped::Lesson,
        e if VIDEO_EXTENSIONS.contains(&e) => Dropped::Video,
        _ => return None,
    })
}

/// YouCookII's annotation file holds a `database` of videos at its top; a lesson does not.
/// Its head is read as every input file is (a pipe in its place cannot block; a file that
/// cannot be read is taken for a lesson, whose loading then names the problem).
fn is_youcook(path: &Path) -> bool {
    let head = crate::fsutil::read_head(path, 4096, crate::limits::DATA).unwrap_or_default();
    let text = String::from_utf8_lossy(&head);
    text.trim_start()
        .strip_prefix('{')
        .is_some_and(|rest| rest.trim_start().starts_with("\"database\""))
}
