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

/// The scene with each object at its pose at the end of a simulation.
pub fn scene_after(scene: &Scene, report: &SimReport) -> Scene {
    let mut next = scene.clone();
    for (object, end) in next.objects.iter_mut().zip(&report.objects) {
        let [x, y, z, w] = end.quat;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let (roll, pitch, yaw) = q.euler_angles();
        object.pose.xyz = end.xyz;
        object.pose.rpy = [roll, pitch, yaw];
    }
    next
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
    let plan = plan_text(robot, scene, skills, vocab, steps, PlanOptions::default())?;
    if let Some(s) = plan.steps.iter().find(|s| !s.ok) {
        return Err(format!(
            "'{}' cannot be planned: {}",
            s.step,
            s.reason.as_deref().unwrap_or("no reason given")
        ));
    }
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
    let mut current = scene.clone();
    for (i, steps) in segments.iter().take(n).enumerate() {
        if steps.trim().is_empty() {
            continue;
        }
        match run_segment(&current, robot, skills, vocab, steps, options) {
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
