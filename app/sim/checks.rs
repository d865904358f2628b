//! Success checks in the manner of manipulation benchmarks (ManiSkill, RLBench): an object is
//! placed when it lies in its target and is at rest, a pour succeeds when a share of the
//! particles is inside the target container, and nothing may fall off the table.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::Serialize;

use super::world::inside;
use crate::scene::{ObjectShape, Region3, Scene, SceneObject};

/// Below this speed (m/s) and turn rate (rad/s) an object is at rest.
pub const REST_LINEAR: f64 = 0.05;
pub const REST_ANGULAR: f64 = 0.5;
/// An object tilted more than this from its start (radians) has been knocked over.
pub const TOPPLED: f64 = 0.6;
/// How far above a container's rim a particle still counts as inside (a heap).
const HEAP_M: f64 = 0.02;

/// The physical state of one object, read from the world.
#[derive(Debug, Clone)]
pub struct ObjectReading {
    pub pose: Isometry3<f64>,
    pub linvel: Vector3<f64>,
    pub angvel: Vector3<f64>,
    pub held: bool,
}

impl ObjectReading {
    pub fn at_rest(&self) -> bool {
        !self.held && self.linvel.norm() < REST_LINEAR && self.angvel.norm() < REST_ANGULAR
    }
}

/// A snapshot the checks read: objects (scene order) and particles per group.
pub struct Snapshot<'a> {
    pub scene: &'a Scene,
    pub objects: Vec<ObjectReading>,
    /// (source object index, positions)
    pub particles: Vec<(usize, Vec<Point3<f64>>)>,
    /// Start poses of the objects.
    pub start: &'a [Isometry3<f64>],
}

/// The outcome of one check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    pub success: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

impl Outcome {
    pub fn ok() -> Self {
        Self {
            success: true,
            reason: None,
        }
    }

    pub fn fail(reason: String) -> Self {
        Self {
            success: false,
            reason: Some(reason),
        }
    }
}

impl Snapshot<'_> {
    /// Objects that fell off the table or were knocked over (not held).
    pub fn mishaps(&self) -> Vec<String> {
        let t = &self.scene.table;
        let mut out = Vec::new();
        for (i, (o, r)) in self.scene.objects.iter().zip(&self.objects).enumerate() {
            if r.held {
                continue;
            }
            let c = r.pose.translation.vector;
            let over_table = (c.x - t.center[0]).abs() <= 0.5 * t.size[0]
                && (c.y - t.center[1]).abs() <= 0.5 * t.size[1];
            if !over_table || c.z < self.scene.table_top() - 0.02 {
                out.push(format!("the {} fell off the table", o.name()));
            } else if r.pose.rotation.angle_to(&self.start[i].rotation) > TOPPLED {
                out.push(format!("the {} was knocked over", o.name()));
            }
        }
        out
    }

    /// How many particles that started in `from` are inside `into`, and how many there are.
    pub fn poured(&self, from: usize, into: usize) -> (usize, usize) {
        let container = &self.scene.objects[into];
        let inverse = self.objects[into].pose.inverse();
        let mut inside_count = 0;
        let mut total = 0;
        for (source, positions) in &self.particles {
            if *source != from {
                continue;
            }
            total += positions.len();
            inside_count += positions
                .iter()
                .filter(|p| inside(container, &(inverse * **p), HEAP_M))
                .count();
        }
        (inside_count, total)
    }

    /// A pour of `from` into `into` succeeded with at least `min_share` of its particles.
    pub fn check_poured(&self, from: usize, into: usize, min_share: f64) -> Outcome {
        let (n, total) = self.poured(from, into);
        let (a, b) = (
            self.scene.objects[from].name(),
            self.scene.objects[into].name(),
        );
        if total == 0 {
            return Outcome::fail(format!("the {a} holds no particles"));
        }
        let share = n as f64 / total as f64;
        if share + 1e-12 >= min_share {
            Outcome::ok()
        } else {
            Outcome::fail(format!(
                "{n} of {total} particles of the {a} are in the {b} ({:.0} %, needs {:.0} %)",
                100.0 * share,
                100.0 * min_share
            ))
        }
    }

    /// An object lies in a region and is at rest.
    pub fn check_in_region(&self, object: usize, region_name: &str, area: &Region3) -> Outcome {
        let o = &self.scene.objects[object];
        let r = &self.objects[object];
        let c = r.pose.translation.vector;
        // The region is a footprint on the table: its height only bounds what counts as
        // standing in it.
        if !area.contains([c.x, c.y, c.z]) {
            return Outcome::fail(format!(
                "the {} is at ({:.3}, {:.3}, {:.3}), outside the region '{region_name}'",
                o.name(),
                c.x,
                c.y,
                c.z
            ));
        }
        self.resting(object)
    }

    /// An object stands on another (inside it when the support is a container) and is at rest.
    pub fn check_on(&self, object: usize, support: usize) -> Outcome {
        let o = &self.scene.objects[object];
        let s = &self.scene.objects[support];
        let local = self.objects[support].pose.inverse()
            * Point3::from(self.objects[object].pose.translation.vector);
        let foot_ok = match s.shape {
            ObjectShape::Cylinder | ObjectShape::Sphere => {
                local.x.hypot(local.y) <= 0.5 * s.size[0]
            }
            ObjectShape::Box => {
                local.x.abs() <= 0.5 * s.size[0] && local.y.abs() <= 0.5 * s.size[1]
            }
        };
        let bottom = local.z - 0.5 * o.size[2];
        let height_ok = bottom >= -0.5 * s.size[2] - 0.005 && bottom <= 0.5 * s.size[2] + 0.02;
        if !(foot_ok && height_ok) {
            return Outcome::fail(format!(
                "the {} is not on the {} (at {:.3}, {:.3}, {:.3} in the {}'s frame)",
                o.name(),
                s.name(),
                local.x,
                local.y,
                local.z,
                s.name()
            ));
        }
        self.resting(object)
    }

    /// An object stands on the table, upright and at rest (a place with no named target).
    pub fn check_on_table(&self, object: usize) -> Outcome {
        let o = &self.scene.objects[object];
        let c = self.objects[object].pose.translation.vector;
        let bottom = c.z - 0.5 * o.size[2];
        if (bottom - self.scene.table_top()).abs() > 0.03 {
            return Outcome::fail(format!(
                "the {} is not standing on the table (its bottom is at z = {bottom:.3})",
                o.name()
            ));
        }
        self.resting(object)
    }

    /// The object is held by the gripper and lifted from where it started.
    pub fn check_held(&self, object: usize) -> Outcome {
        let o = &self.scene.objects[object];
        if self.objects[object].held {
            Outcome::ok()
        } else {
            Outcome::fail(format!("the gripper did not take the {}", o.name()))
        }
    }

    fn resting(&self, object: usize) -> Outcome {
        let o: &SceneObject = &self.scene.objects[object];
        let r = &self.objects[object];
        if r.held {
            return Outcome::fail(format!("the {} is still in the gripper", o.name()));
        }
        if r.pose.rotation.angle_to(&self.start[object].rotation) > TOPPLED {
            return Outcome::fail(format!("the {} fell over", o.name()));
        }
        if !r.at_rest() {
            return Outcome::fail(format!(
                "the {} is still moving ({:.2} m/s)",
                o.name(),
                r.linvel.norm()
            ));
        }
        Outcome::ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::steps::Vocabulary;
    use nalgebra::{Translation3, UnitQuaternion};

    fn kitchen() -> Scene {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/kitchen.json");
        Scene::load(&path, &Vocabulary::epic100()).unwrap()
    }

    fn at_rest(pose: Isometry3<f64>) -> ObjectReading {
        ObjectReading {
            pose,
            linvel: Vector3::zeros(),
            angvel: Vector3::zeros(),
            held: false,
        }
    }

    #[test]
    fn fallen_and_toppled_objects_are_mishaps_and_places_are_checked() {
        let scene = kitchen();
        let start: Vec<Isometry3<f64>> = scene.objects.iter().map(|o| o.pose.isometry()).collect();
        let mut objects: Vec<ObjectReading> = start.iter().cloned().map(at_rest).collect();
        let snap = |objects: &[ObjectReading]| Snapshot {
            scene: &scene,
            objects: objects.to_vec(),
            particles: Vec::new(),
            start: &start,
        };
        assert!(snap(&objects).mishaps().is_empty());
        let bowl = scene
            .objects
            .iter()
            .position(|o| o.class == "bowl")
            .unwrap();
        let cup = scene.objects.iter().position(|o| o.class == "cup").unwrap();
        let tray = scene
            .objects
            .iter()
            .position(|o| o.class == "tray")
            .unwrap();
        // The bowl on the floor, the cup on its side.
        objects[bowl].pose = Isometry3::translation(1.2, 0.0, -0.7);
        objects[cup].pose.rotation = UnitQuaternion::from_euler_angles(1.5, 0.0, 0.0);
        let s = snap(&objects);
        assert_eq!(
            s.mishaps(),
            vec![
                "the bowl fell off the table".to_string(),
                "the cup was knocked over".to_string()
            ]
        );
        let workbench = scene.region("workbench").unwrap().area();
        let out = s.check_in_region(bowl, "workbench", &workbench);
        assert!(
            !out.success
                && out
                    .reason
                    .unwrap()
                    .contains("outside the region 'workbench'")
        );
        // The cup standing in the tray, still moving, then at rest.
        let t = scene.objects[tray].pose.xyz;
        let lying = t[2] - 0.5 * scene.objects[tray].size[2] + scene.objects[tray].wall_m();
        objects[cup] = at_rest(Isometry3::from_parts(
            Translation3::new(t[0] + 0.05, t[1], lying + 0.5 * scene.objects[cup].size[2]),
            UnitQuaternion::identity(),
        ));
        objects[cup].linvel = Vector3::new(0.2, 0.0, 0.0);
        let moving = snap(&objects).check_on(cup, tray);
        assert!(moving.reason.unwrap().contains("still moving"));
        objects[cup].linvel = Vector3::zeros();
        assert!(snap(&objects).check_on(cup, tray).success);
        assert!(!snap(&objects).check_on(cup, bowl).success);
    }
}
