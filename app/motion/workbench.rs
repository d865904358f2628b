//! A scene with its robot: the robot a scene names, its resting configuration, the
//! scene's warnings that need the robot (what lies beyond its reach), and the
//! [`Workbench`]: scene, robot, skills and vocabulary loaded once, for planning steps in it
//! (the studio's preview, `sous plan`, `sous simulate`, kitchen-bench).

use std::path::{Path, PathBuf};
use std::sync::Arc;

pub use super::planner::home_configuration;
use super::planner::{Plan, PlanError, PlanOptions, plan_text};
use super::robot::{Robot, RobotError};
use super::skills::{SkillError, SkillLibrary};
use crate::scene::{Scene, SceneError};
use crate::steps::Vocabulary;

/// Why a workbench cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum WorkbenchError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Robot(#[from] RobotError),
    #[error(transparent)]
    Skills(#[from] SkillError),
}

/// The kitchen steps are planned in: a scene, its robot, the skill library and the
/// vocabulary the steps are read with.
pub struct Workbench {
    pub scene_path: PathBuf,
    pub scene: Scene,
    pub robot: Robot,
    /// Shared: workbenches of many scenes use one library (fitting its DMPs takes a while).
    pub skills: Arc<SkillLibrary>,
    pub vocab: Arc<Vocabulary>,
}

impl Workbench {
    /// Loads the scene at `scene_path` with its robot, and the skills in `skills_dir` (else
    /// the bundled library).
    pub fn load(
        scene_path: &Path,
        vocab: Arc<Vocabulary>,
        skills_dir: Option<&Path>,
    ) -> Result<Self, WorkbenchError> {
        let scene = Scene::load(scene_path, &vocab)?;
        let skills = match skills_dir {
            Some(dir) => SkillLibrary::load(dir)?,
            None => SkillLibrary::bundled()?,
        };
        Self::new(scene_path, scene, Arc::new(skills), vocab)
    }

    /// A workbench of a scene already read (its robot loaded beside `scene_path`).
    pub fn new(
        scene_path: &Path,
        scene: Scene,
        skills: Arc<SkillLibrary>,
        vocab: Arc<Vocabulary>,
    ) -> Result<Self, WorkbenchError> {
        let robot = load_robot(&scene, scene_path)?;
        tracing::info!(
            "workbench {}: {} objects, {} tasks; robot {} ({} joints it moves)",
            scene_path.display(),
            scene.objects.len(),
            scene.tasks.len(),
            robot.name,
            robot.dof()
        );
        Ok(Self {
            scene_path: scene_path.to_path_buf(),
            scene,
            robot,
            skills,
            vocab,
        })
    }

    /// Plans `steps` (their text form) from `start` (else the scene as loaded).
    pub fn plan(
        &self,
        steps: &str,
        start: Option<&Scene>,
        options: PlanOptions,
    ) -> Result<Plan, PlanError> {
        let started = std::time::Instant::now();
        let plan = plan_text(
            &self.robot,
            start.unwrap_or(&self.scene),
            &self.skills,
            &self.vocab,
            steps,
            options,
        )?;
        tracing::info!(
            "planned {} steps ({} can be done) as {} skill calls, {} samples, in {:.0} ms",
            plan.steps.len(),
            plan.steps.iter().filter(|s| s.reason.is_none()).count(),
            plan.skill_calls.len(),
            plan.trajectory.len(),
            started.elapsed().as_secs_f64() * 1e3
        );
        Ok(plan)
    }

    /// The name of the robot's root link (the frame its trajectories are in).
    pub fn root_frame(&self) -> String {
        self.robot.root_frame()
    }
}

/// The scene's robot: its URDF resolved against the scene file's folder, or the bundled
/// arm for `builtin`.
pub fn load_robot(scene: &Scene, scene_path: &Path) -> Result<Robot, RobotError> {
    match scene.robot_urdf(scene_path) {
        Some(urdf) => {
            // A scene passed around with a lesson names its robot inside its own trees,
            // as a lesson names its files (see lesson::trust).
            if let Some(outside) = crate::paths::outside_of_file(scene_path, &urdf) {
                return Err(RobotError::Invalid {
                    path: scene_path.to_path_buf(),
                    element: "robot.urdf".into(),
                    message: format!(
                        "{} lies outside the scene's folder; use --allow-outside only if you trust where the scene came from",
                        outside.display()
                    ),
                });
            }
            Robot::load(&urdf, &[])
        }
        None => Ok(Robot::bundled_arm()),
    }
}

/// Problems that do not stop a scene from loading but make a task unlikely to work: objects
/// that overlap (physics pushes them apart) and objects beyond the arm's reach.
pub fn warnings(scene: &Scene, robot: &Robot) -> Vec<String> {
    let mut out = scene.overlaps();
    for name in scene.robot.home.keys() {
        if robot.joint(name).is_none() {
            out.push(format!(
                "robot.home names the joint '{}', which the robot does not have: nothing can be planned",
                crate::fsutil::excerpt(name)
            ));
        }
    }
    if robot.link(&scene.robot.grasp_frame).is_none() {
        out.push(format!(
            "robot.grasp_frame '{}' is not a link of the robot: nothing can be grasped",
            crate::fsutil::excerpt(&scene.robot.grasp_frame)
        ));
    }
    let base = scene.robot.base.isometry();
    if let Some(grasp) = robot.link(&scene.robot.grasp_frame) {
        // An upper bound of the reach: the lengths of the chain's links laid end to end.
        let chain = robot.chain(grasp);
        let reach: f64 = chain
            .iter()
            .skip(1)
            .map(|&j| robot.joints[j].origin.translation.vector.norm())
            .sum::<f64>()
            .max(1e-9);
        let first = chain
            .first()
            .map(|&j| base * robot.joints[j].origin.translation.vector)
            .unwrap_or_else(|| base.translation.vector);
        for o in &scene.objects {
            let d = (nalgebra::Vector3::from(o.pose.xyz) - first).norm();
            if d > reach {
                out.push(format!(
                    "object '{}' is {d:.2} m from the arm's shoulder, beyond its reach ({reach:.2} m)",
                    o.name()
                ));
            }
        }
    }
    out
}
