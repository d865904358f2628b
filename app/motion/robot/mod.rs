//! Robots: URDF models, forward kinematics, the Jacobian and inverse kinematics.

mod ik;
mod mesh;
mod model;
mod normalize;

pub use ik::{IkOptions, IkSolution};
pub use mesh::{TriangleMesh, load_mesh};
pub use model::{
    Joint, JointKind, Link, Mimic, Robot, RobotError, Shape, Visual, pose_from_xyz_rpy,
    resolve_mesh,
};

/// The arm sous ships (`assets/robots/sous_arm.urdf`): Panda kinematics, a parallel gripper
/// and a `grasp` frame.
pub const BUNDLED_ARM_URDF: &str = include_str!("../../../assets/robots/sous_arm.urdf");

/// The name of the bundled arm's grasp frame.
pub const GRASP_FRAME: &str = "grasp";

impl Robot {
    /// The bundled arm.
    pub fn bundled_arm() -> Self {
        let path = std::path::Path::new("assets/robots/sous_arm.urdf");
        Self::from_urdf_str(BUNDLED_ARM_URDF, path, std::path::Path::new("."), &[])
            .unwrap_or_else(|e| panic!("the bundled arm is malformed: {e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use std::f64::consts::PI;

    #[test]
    fn named_materials_give_their_colour() {
        let robot = Robot::bundled_arm();
        let colour = |link: &str| robot.links[robot.link(link).unwrap()].visuals[0].rgba;
        assert_eq!(colour("base"), Some([0.35, 0.36, 0.38, 1.0]));
        assert_eq!(colour("link7"), Some([0.15, 0.15, 0.16, 1.0]));
        let inline = r#"<robot name="r"><link name="a"><visual><geometry><box size="1 1 1"/></geometry>
            <material name="m"><color rgba="0.1 0.2 0.3 1"/></material></visual></link></robot>"#;
        let here = std::path::Path::new(".");
        let r = Robot::from_urdf_str(inline, &here.join("r.urdf"), here, &[]).unwrap();
        assert_eq!(r.links[0].visuals[0].rgba, Some([0.1, 0.2, 0.3, 1.0]));
    }

    #[test]
    fn bundled_arm_matches_the_published_kinematics() {
        let arm = Robot::bundled_arm();
        assert_eq!(arm.dof(), 8, "seven arm joints and the finger");
        let flange = arm.link("flange").unwrap();
        let at_zero = arm.forward(&[0.0; 8])[flange];
        let t = at_zero.translation.vector;
        assert!((t - Vector3::new(0.088, 0.0, 0.926)).norm() < 1e-9, "{t}");
        let r = at_zero.rotation.to_rotation_matrix().into_inner();
        assert!(
            (r - Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0))).norm() < 1e-9,
            "{r}"
        );
        let ready = [
            0.0,
            -PI / 4.0,
            0.0,
            -3.0 * PI / 4.0,
            0.0,
            PI / 2.0,
            PI / 4.0,
            0.0,
        ];
        let t = arm.forward(&ready)[flange].translation.vector;
        assert!((t - Vector3::new(0.307, 0.0, 0.590)).norm() < 1e-3, "{t}");
    }

    #[test]
    fn mimic_fingers_open_together() {
        let arm = Robot::bundled_arm();
        let q = arm.configuration("finger_joint1=0.03").unwrap();
        let poses = arm.forward(&q);
        let (l, r) = (
            poses[arm.link("left_finger").unwrap()],
            poses[arm.link("right_finger").unwrap()],
        );
        assert!(((l.translation.vector - r.translation.vector).norm() - 0.06).abs() < 1e-12);
        assert!(
            arm.configuration("finger_joint2=0.01").is_err(),
            "a mimic joint cannot be set"
        );
        assert!(arm.configuration("elbow=1").is_err());
        assert!(arm.configuration("joint1=abc").is_err());
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let arm = Robot::bundled_arm();
        let link = arm.link(GRASP_FRAME).unwrap();
        let q = [0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.6, 0.02];
        let jac = arm.jacobian(&q, link, &Vector3::zeros());
        let h = 1e-6;
        for c in 0..arm.dof() {
            let mut qp = q;
            qp[c] += h;
            let (a, b) = (arm.forward(&q)[link], arm.forward(&qp)[link]);
            let dp = (b.translation.vector - a.translation.vector) / h;
            let dr = (b.rotation * a.rotation.inverse()).scaled_axis() / h;
            for r in 0..3 {
                assert!((jac[(r, c)] - dp[r]).abs() < 1e-5, "linear {r},{c}");
                assert!((jac[(r + 3, c)] - dr[r]).abs() < 1e-5, "angular {r},{c}");
            }
        }
    }

    #[test]
    fn malformed_urdfs_name_the_element() {
        let p = std::path::Path::new("bad.urdf");
        let dir = std::path::Path::new(".");
        let robot = |body: &str| format!("<robot name=\"r\">{body}</robot>");
        let cases = [
            (
                robot(
                    "<link name=\"a\"/><joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>",
                ),
                "joint 'j': its child link 'b' does not exist",
            ),
            (
                robot("<link name=\"a\"/><link name=\"b\"/>"),
                "more than one root",
            ),
            (
                robot(
                    "<link name=\"a\"/><link name=\"b\"/><joint name=\"j1\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint><joint name=\"j2\" type=\"fixed\"><parent link=\"b\"/><child link=\"a\"/></joint>",
                ),
                "cycle",
            ),
            (
                robot(
                    "<link name=\"a\"/><link name=\"b\"/><joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 0 0\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>",
                ),
                "axis is zero",
            ),
            (
                "<robot name=\"r\"><link name=\"a\">".to_string(),
                "not a valid URDF",
            ),
            (
                "<robot><link name=\"a\"/></robot>".to_string(),
                "it has no name",
            ),
            (
                robot("<link name=\"a\"/><link name=\"a\"/>"),
                "link 'a': the name is used twice",
            ),
        ];
        // What ROS tools read is read: a floating joint (shown at its origin, not planned), a
        // fixed joint with a zero axis, a mimic of a joint that does not exist (it holds its
        // offset), a <limit> without velocity and effort, a second <axis> (the first counts).
        let ros = robot(
            "<link name=\"a\"/><link name=\"b\"/><link name=\"c\"/><link name=\"d\"/>\
             <joint name=\"float\" type=\"floating\"><parent link=\"a\"/><child link=\"b\"/></joint>\
             <joint name=\"f\" type=\"fixed\"><parent link=\"b\"/><child link=\"c\"/><axis xyz=\"0 0 0\"/></joint>\
             <joint name=\"m\" type=\"revolute\"><parent link=\"c\"/><child link=\"d\"/><axis xyz=\"0 0 1\"/><axis xyz=\"1 0 0\"/>\
             <limit lower=\"-1\" upper=\"1\"/><mimic joint=\"nope\" offset=\"0.5\"/></joint>",
        );
        let r = Robot::from_urdf_str(&ros, p, dir, &[]).unwrap();
        assert_eq!(r.dof(), 0);
        assert_eq!(r.joints[0].kind, JointKind::Floating);
        assert_eq!(r.joints[2].mimic.unwrap().master, None);
        assert_eq!(r.joint_values(&[])[2], 0.5);
        assert_eq!(r.joints[2].axis.into_inner(), Vector3::z());
        assert_eq!(r.joints[2].velocity_limit, None);
        for (text, expected) in cases {
            let err = Robot::from_urdf_str(&text, p, dir, &[])
                .unwrap_err()
                .to_string();
            assert!(
                err.starts_with("bad.urdf: ") && err.contains(expected),
                "{err} should contain {expected}"
            );
        }
    }
}
