//! The state of the kitchen at one instant: what the renderer draws and `--record` stores.

use serde::{Deserialize, Serialize};

/// One object of the scene at one instant (scene order, `SceneObject::name`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectState {
    pub name: String,
    /// Centre in the world frame (metres).
    pub xyz: [f64; 3],
    /// Orientation as a unit quaternion `[x, y, z, w]`.
    pub quat: [f64; 4],
}

/// A group of particles poured from one object (its `contents`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticleGroup {
    /// The object the particles start in.
    pub source: String,
    /// The EPIC noun class of the contents (`milk`, `cereal`, ...).
    pub class: String,
    pub radius_m: f64,
    /// Positions in the world frame (metres, f32 is far finer than a particle).
    pub positions: Vec<[f32; 3]>,
}

/// Everything that moves, at time `t`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldState {
    pub t: f64,
    /// Values of the robot's active joints, in the order of `Plan::joints`.
    pub q: Vec<f64>,
    /// Finger opening in metres (0 closed).
    pub gripper: f64,
    pub objects: Vec<ObjectState>,
    pub particles: Vec<ParticleGroup>,
}

impl ObjectState {
    /// The pose as an isometry.
    pub fn pose(&self) -> nalgebra::Isometry3<f64> {
        let [x, y, z, w] = self.quat;
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(self.xyz[0], self.xyz[1], self.xyz[2]),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
        )
    }

    /// An object state from a pose.
    pub fn from_pose(name: &str, pose: &nalgebra::Isometry3<f64>) -> Self {
        let t = pose.translation.vector;
        let q = pose.rotation.coords; // [i, j, k, w]
        Self {
            name: name.to_string(),
            xyz: [t.x, t.y, t.z],
            quat: [q.x, q.y, q.z, q.w],
        }
    }
}
