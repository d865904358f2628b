//! Poses as URDF and scene files write them: a position and roll, pitch, yaw.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

/// Builds a pose from URDF `xyz` and `rpy` (roll about x, then pitch about y, then yaw about
/// z, in the fixed frame).
pub fn pose_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}
