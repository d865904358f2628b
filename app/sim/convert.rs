//! The one boundary between sous' geometry (nalgebra, f64) and rapier's public math (glam, f32).

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose, Rotation, Vector};

/// A rapier pose from an isometry.
pub fn pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.coords; // [i, j, k, w]
    Pose::from_parts(
        vector(&t),
        Rotation::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32).normalize(),
    )
}

/// An isometry from a rapier pose.
pub fn isometry(pose: &Pose) -> Isometry3<f64> {
    let t = pose.translation;
    let r = pose.rotation;
    Isometry3::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::from_quaternion(Quaternion::new(
            r.w as f64, r.x as f64, r.y as f64, r.z as f64,
        )),
    )
}

/// A rapier vector from a nalgebra vector.
pub fn vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// A rapier vector from a point.
pub fn point(p: &Point3<f64>) -> Vector {
    vector(&p.coords)
}

/// A nalgebra point from a rapier vector.
pub fn to_point(v: Vector) -> Point3<f64> {
    Point3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// A nalgebra vector from a rapier vector.
pub fn to_vector(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_survive_the_round_trip() {
        let iso = Isometry3::from_parts(
            Translation3::new(0.3, -0.2, 0.7),
            UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0),
        );
        let back = isometry(&pose(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-6);
        let p = Point3::new(0.1, 0.2, 0.3);
        let moved = pose(&iso).transform_point(point(&p));
        assert!((to_point(moved) - iso * p).norm() < 1e-6);
    }
}
