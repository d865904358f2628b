//! Where a lesson's segment starts: the world the earlier segments leave behind.
//!
//! A segment of a lesson (`pour cereal bowl`) is done in the kitchen as the segments before
//! it left it (the bowl already put down), as MoveIt and RViz plan from the robot's current
//! state. The earlier segments are planned and simulated one at a time, each from the state
//! the one before left; their objects' resting poses make the next segment's scene. The arm
//! starts each segment from its home configuration, where every plan begins and ends.

use nalgebra::{Quaternion, UnitQuaternion};

use super::{SimOptions, SimReport, simulate};
use crate::motion::planner::{PlanOptions, plan_text};
use crate::motion::robot::Robot;
use crate::motion::skills::SkillLibrary;
use crate::scene::Scene;
use crate::steps::Vocabulary;

/// An earlier segment that could not be done: the segment (from 0) and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SegmentFailure {
    pub segment: usize,
    pub reason: String,
}

/// The world at the start of a segment.
#[derive(Debug, Clone)]
pub struct SegmentStart {
    /// The scene with the objects where the earlier segments left them.
    pub scene: Scene,
    /// The first earlier segment that failed; the scene is then the state before it (the last
    /// one reached).
    pub failure: Option<SegmentFailure>,
}

/// The scene with its objects at these poses (centre, unit quaternion `[x, y, z, w]`), in
/// the scene's order.
fn scene_with_poses<'a>(
    scene: &Scene,
    poses: impl Iterator<Item = (&'a [f64; 3], &'a [f64; 4])>,
) -> Scene {
    let mut next = scene.clone();
    for (object, (xyz, quat)) in next.objects.iter_mut().zip(poses) {
        let [x, y, z, w] = *quat;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let (roll, pitch, yaw) = q.euler_angles();
        object.pose.xyz = *xyz;
        object.pose.rpy = [roll, pitch, yaw];
    }
    next
}

/// The scene with each object at its pose at the end of a simulation.
pub fn scene_after(scene: &Scene, report: &SimReport) -> Scene {
    scene_with_poses(scene, report.objects.iter().map(|o| (&o.xyz, &o.quat)))
}

/// How the segments before one are played to find the world it starts in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Replay {
    /// Simulated, as the arm and the objects really move (seconds a segment).
    Physics,
    /// Replayed without physics: each object where the hand put it (milliseconds; what the
    /// preview shows first, until the simulation replaces it).
    Kinematic,
}

/// Plans `steps` (one segment) in `scene`, every step of it performable, or why not.
fn plan_segment(
    scene: &Scene,
    robot: &Robot,
    skills: &SkillLibrary,
    vocab: &Vocabulary,
    steps: &str,
) -> Result<crate::motion::planner::Plan, String> {
    let plan = plan_text(robot, scene, skills, vocab, steps, PlanOptions::default())
        .map_err(|e| e.to_string())?;
    if let Some(s) = plan.steps.iter().find(|s| !s.ok) {
        return Err(format!(
            "'{}' cannot be planned: {}",
            s.step,
            s.reason.as_deref().unwrap_or("no reason given")
        ));
    }
    Ok(plan)
}

/// Plans `steps` (one segment) in `scene` and replays the plan without physics; the scene
/// it leaves, or why not.
pub fn run_segment_kinematic(
    scene: &Scene,
    robot: &Robot,
    skills: &SkillLibrary,
    vocab: &Vocabulary,
    steps: &str,
    options: &SimOptions,
) -> Result<Scene, String> {
    let plan = plan_segment(scene, robot, skills, vocab, steps)?;
    let state = super::replay::state_at(scene, robot, &plan, plan.duration_secs(), options.seed)?;
    Ok(scene_with_poses(
        scene,
        state.objects.iter().map(|o| (&o.xyz, &o.quat)),
    ))
}

/// Plans and simulates `steps` (one segment) in `scene`; the scene it leaves, or why not.
pub fn run_segment(
    scene: &Scene,
    robot: &Robot,
    skills: &SkillLibrary,
    vocab: &Vocabulary,
    steps: &str,
    options: &SimOptions,
) -> Result<Scene, String> {
    let plan = plan_segment(scene, robot, skills, vocab, steps)?;
    let report = simulate(scene, robot, &plan, None, options, None).map_err(|e| e.to_string())?;
    if let Some(s) = report.steps.iter().find(|s| !s.success) {
        return Err(format!(
            "'{}' failed in simulation: {}",
            s.step,
            s.reason.as_deref().unwrap_or("no reason given")
        ));
    }
    Ok(scene_after(scene, &report))
}

/// The world at the start of segment `n`, given every segment's steps (`segments[i]`, the
/// steps text of segment i). Segments without steps leave the world as it is.
pub fn start_of_segment(
    scene: &Scene,
    robot: &Robot,
    skills: &SkillLibrary,
    vocab: &Vocabulary,
    segments: &[String],
    n: usize,
    options: &SimOptions,
) -> SegmentStart {
    start_of_segment_by(
        Replay::Physics,
        scene,
        robot,
        skills,
        vocab,
        segments,
        n,
        options,
    )
}

/// [`start_of_segment`], the earlier segments played as `replay` says.
#[allow(clippy::too_many_arguments)]
pub fn start_of_segment_by(
    replay: Replay,
    scene: &Scene,
    robot: &Robot,
    skills: &SkillLibrary,
    vocab: &Vocabulary,
    segments: &[String],
    n: usize,
    options: &SimOptions,
) -> SegmentStart {
    let run = match replay {
        Replay::Physics => run_segment,
        Replay::Kinematic => run_segment_kinematic,
    };
    let mut current = scene.clone();
    let mut replayed = 0;
    for (i, steps) in segments.iter().take(n).enumerate() {
        if steps.trim().is_empty() {
            continue;
        }
        replayed += steps.split(',').count();
        let max = crate::limits::REPLAY_STEPS;
        if replayed > max {
            return SegmentStart {
                scene: current,
                failure: Some(SegmentFailure {
                    segment: i,
                    reason: format!(
                        "not replayed: the segments before it hold more than {max} steps, so the preview starts from the world the earlier ones leave"
                    ),
                }),
            };
        }
        match run(&current, robot, skills, vocab, steps, options) {
            Ok(next) => current = next,
            Err(reason) => {
                return SegmentStart {
                    scene: current,
                    failure: Some(SegmentFailure { segment: i, reason }),
                };
            }
        }
    }
    SegmentStart {
        scene: current,
        failure: None,
    }
}

/// Why a lesson cannot be rehearsed.
#[derive(Debug, thiserror::Error)]
pub enum RehearseError {
    #[error(transparent)]
    Lesson(#[from] crate::lesson::LessonError),
    #[error(
        "{0}: the lesson names no scene: give --scene FILE (or --scene sous:kitchen, the bundled kitchen), or choose one in the studio's Scene menu"
    )]
    NoScene(std::path::PathBuf),
    #[error(transparent)]
    Workbench(#[from] crate::motion::workbench::WorkbenchError),
    #[error("--segment {}: {path} has {count} segments (1 to {count})", segment + 1)]
    NoSegment {
        path: std::path::PathBuf,
        segment: usize,
        count: usize,
    },
    #[error("{path}: segment {} has no steps", segment + 1)]
    EmptySegment {
        path: std::path::PathBuf,
        segment: usize,
    },
}

/// A lesson (or one of its segments) ready to plan: the workbench of its scene, the scene
/// the steps start in, the steps, and the task that judges them.
pub struct LessonRehearsal {
    pub workbench: crate::motion::workbench::Workbench,
    /// The scene the steps start in: the earlier segments' end state for a segment.
    pub start: Scene,
    /// An earlier segment that failed (the segment then starts from the state before it).
    pub start_failure: Option<SegmentFailure>,
    pub steps: String,
    /// The lesson's task, which judges the whole lesson (not a segment).
    pub task: Option<String>,
}

/// The lesson at `path`, whole (`segment` None) or one segment (from 0), in its own scene
/// with the skills in `skills_dir` (else the bundled ones). What `sous plan --lesson` and
/// `sous simulate --lesson` run.
pub fn rehearse_lesson(
    path: &std::path::Path,
    segment: Option<usize>,
    vocab: std::sync::Arc<Vocabulary>,
    skills_dir: Option<&std::path::Path>,
    scene: Option<&std::path::Path>,
    options: &SimOptions,
) -> Result<LessonRehearsal, RehearseError> {
    let lesson = crate::lesson::LoadedLesson::load(path)?;
    let scene = scene
        .map(std::path::Path::to_path_buf)
        .or_else(|| lesson.scene_path())
        .ok_or_else(|| RehearseError::NoScene(lesson.path.clone()))?;
    let workbench = crate::motion::workbench::Workbench::load(&scene, vocab, skills_dir)?;
    let segments: Vec<String> = lesson
        .lesson
        .segments
        .iter()
        .map(crate::lesson::Segment::steps_text)
        .collect();
    let Some(n) = segment else {
        let task = lesson
            .lesson
            .task()
            .filter(|t| workbench.scene.task(t).is_some())
            .map(str::to_string);
        // Segments without steps are left out (not an empty step between commas).
        let steps = segments
            .iter()
            .filter(|s| !s.is_empty())
            .cloned()
            .collect::<Vec<_>>()
            .join(", ");
        return Ok(LessonRehearsal {
            start: workbench.scene.clone(),
            workbench,
            start_failure: None,
            steps,
            task,
        });
    };
    if n >= segments.len() {
        return Err(RehearseError::NoSegment {
            path: lesson.path.clone(),
            segment: n,
            count: segments.len(),
        });
    }
    if segments[n].is_empty() {
        return Err(RehearseError::EmptySegment {
            path: lesson.path.clone(),
            segment: n,
        });
    }
    let start = start_of_segment(
        &workbench.scene,
        &workbench.robot,
        &workbench.skills,
        &workbench.vocab,
        &segments,
        n,
        options,
    );
    Ok(LessonRehearsal {
        start: start.scene,
        start_failure: start.failure,
        workbench,
        steps: segments[n].clone(),
        task: None,
    })
}
