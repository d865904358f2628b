//! A scene with its robot: the robot a scene names, its resting configuration, and the
//! scene's warnings that need the robot (what lies beyond its reach).

use std::path::Path;

use super::robot::{Robot, RobotError};
use crate::scene::Scene;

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

/// The robot's resting configuration (`robot.home`) as values of its active joints;
/// joints not named are 0.
pub fn home_configuration(scene: &Scene, robot: &Robot) -> Result<Vec<f64>, String> {
    let mut q = vec![0.0; robot.dof()];
    for (name, v) in &scene.robot.home {
        let j = robot.joint(name).ok_or_else(|| {
            format!("robot.home names joint '{name}', which the robot does not have")
        })?;
        let slot = robot
            .active_joints()
            .iter()
            .position(|&a| a == j)
            .ok_or_else(|| format!("robot.home sets '{name}', which cannot move"))?;
        q[slot] = *v;
    }
    Ok(q)
}

/// Problems that do not stop a scene from loading but make a task unlikely to work: objects
/// that overlap (physics pushes them apart) and objects beyond the arm's reach.
pub fn warnings(scene: &Scene, robot: &Robot) -> Vec<String> {
    let mut out = scene.overlaps();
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
