//! `sous plan --lesson` and `sous simulate --lesson`: a lesson's steps in its own scene, a
//! segment from where the segments before it leave the kitchen.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use crate::lesson::LoadedLesson;
use crate::motion::robot::Robot;
use crate::motion::skills::SkillLibrary;
use crate::scene::Scene;
use crate::sim::SimOptions;
use crate::sim::lesson::start_of_segment;
use crate::steps::Vocabulary;

/// What to plan for a lesson (or one of its segments), and where.
pub(super) struct LessonJob {
    pub scene_path: PathBuf,
    /// The scene the steps start in (the earlier segments' end state for a segment).
    pub scene: Scene,
    pub robot: Robot,
    pub steps: String,
    /// The lesson's task, which judges the whole lesson (not a segment).
    pub task: Option<String>,
}

pub(super) fn lesson_job(
    path: &Path,
    segment: Option<usize>,
    vocab: &Vocabulary,
    skills: &SkillLibrary,
    options: &SimOptions,
) -> anyhow::Result<LessonJob> {
    let lesson = LoadedLesson::load(path)?;
    let scene_rel = lesson
        .lesson
        .scene
        .as_deref()
        .with_context(|| format!("{}: the lesson names no scene", lesson.path.display()))?;
    let scene_path = lesson.resolve(scene_rel);
    let scene = Scene::load(&scene_path, vocab)?;
    let robot = crate::motion::workbench::load_robot(&scene, &scene_path)?;
    let segments: Vec<String> = lesson
        .lesson
        .segments
        .iter()
        .map(|s| {
            s.steps
                .iter()
                .map(|e| e.step.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        })
        .collect();
    let Some(n) = segment else {
        let task = lesson
            .lesson
            .metadata
            .extra
            .get("task")
            .and_then(|v| v.as_str())
            .filter(|t| scene.task(t).is_some())
            .map(str::to_string);
        return Ok(LessonJob {
            scene_path,
            scene,
            robot,
            steps: segments
                .iter()
                .filter(|s| !s.is_empty())
                .cloned()
                .collect::<Vec<_>>()
                .join(", "),
            task,
        });
    };
    if n >= segments.len() {
        bail!(
            "--segment {n}: {} has {} segments (0 to {})",
            lesson.path.display(),
            segments.len(),
            segments.len().saturating_sub(1)
        );
    }
    if segments[n].is_empty() {
        bail!("{}: segment {n} has no steps", lesson.path.display());
    }
    let start = start_of_segment(&scene, &robot, skills, vocab, &segments, n, options);
    if let Some(f) = &start.failure {
        eprintln!(
            "warning: {}: segment {} failed ({}); segment {n} starts from the state before it",
            lesson.path.display(),
            f.segment,
            f.reason
        );
    }
    Ok(LessonJob {
        scene_path,
        scene: start.scene,
        robot,
        steps: segments[n].clone(),
        task: None,
    })
}
