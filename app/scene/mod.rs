//! Scenes (`sous.scene/1`): the workbench a lesson is planned, simulated and rendered in: the
//! table and its regions, the objects on it (EPIC noun class, instance name, pose, size, how
//! they are grasped, what they hold), the robot and its base pose, and the tasks with their
//! goal conditions. Lengths in metres, world frame on the table top, z up.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::fsutil::{FileError, parse_json, read_text};
use crate::steps::Vocabulary;

/// The `format` of scene files.
pub const SCENE_FORMAT: &str = "sous.scene/1";

/// A position and an orientation (roll, pitch, yaw in radians, as in URDF).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    pub xyz: [f64; 3],
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl Pose {
    /// The pose as an isometry (world from object).
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        crate::geometry::pose_from_xyz_rpy(self.xyz, self.rpy)
    }

    /// The pose of an isometry: its translation, and roll, pitch, yaw as [`Self::isometry`]
    /// reads them.
    pub fn from_isometry(iso: &nalgebra::Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let (roll, pitch, yaw) = iso.rotation.euler_angles();
        Self {
            xyz: [t.x, t.y, t.z],
            rpy: [roll, pitch, yaw],
        }
    }
}

/// An axis-aligned box: its centre and full size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Region3 {
    pub center: [f64; 3],
    pub size: [f64; 3],
}

impl Region3 {
    /// Whether a point lies inside the box.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|i| (p[i] - self.center[i]).abs() <= 0.5 * self.size[i])
    }
}

/// A named area of the table, where things are put.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Region {
    pub name: String,
    pub center: [f64; 3],
    pub size: [f64; 3],
}

impl Region {
    /// The region as a box.
    pub fn area(&self) -> Region3 {
        Region3 {
            center: self.center,
            size: self.size,
        }
    }
}

/// The robot: its URDF (relative to the scene file; `builtin` for the bundled arm), where its
/// base stands, the frame that grasps, and its resting configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotPlacement {
    pub urdf: String,
    pub base: Pose,
    pub grasp_frame: String,
    /// Joint values of the resting pose, `name -> value` (joints not named are 0).
    #[serde(default)]
    pub home: std::collections::BTreeMap<String, f64>,
    /// Limits a URDF cannot hold, `joint name -> limits` (MoveIt's `joint_limits.yaml`
    /// keys): the robot's published acceleration and jerk limits, which every plan keeps.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub joint_limits: std::collections::BTreeMap<String, JointLimits>,
}

/// A joint's acceleration and jerk limits (rad/s^2, rad/s^3; m/s^2, m/s^3 for a sliding
/// joint), as MoveIt's `joint_limits.yaml` names them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct JointLimits {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_acceleration: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_jerk: Option<f64>,
}

/// The rough shape of an object, for grasping, simulation and rendering.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectShape {
    Box,
    Cylinder,
    Sphere,
}

/// How the robot takes an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GraspStyle {
    /// From above (bowls, cups).
    Top,
    /// From the side (bottles, cartons).
    Side,
}

/// What an object holds and pours: particles of a noun class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Contents {
    /// The EPIC noun class of the contents (`cereal`, `milk`).
    pub class: String,
    /// How many particles stand for it in the simulator.
    pub particles: u32,
}

/// One object on the workbench.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// The EPIC noun class (`bowl`, `juice`).
    pub class: String,
    /// A name that tells objects of one class apart (`juice:orange`); steps may use it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instance: Option<String>,
    pub pose: Pose,
    pub shape: ObjectShape,
    /// Full size along x, y, z (a cylinder's diameter is x).
    pub size: [f64; 3],
    #[serde(default = "default_mass")]
    pub mass_kg: f64,
    #[serde(default)]
    pub graspable: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grasp: Option<GraspStyle>,
    /// Open on top: things can be poured or put into it.
    #[serde(default)]
    pub container: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contents: Option<Contents>,
    /// Where `put <this>` places it when the step names no place.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub place_region: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rgba: Option<[f64; 4]>,
    /// The AprilTag stuck on the object, by which a camera finds it (`sous scene locate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tag: Option<Tag>,
}

/// An AprilTag family sous prints, renders and detects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum TagFamily {
    #[serde(rename = "tag36h11")]
    Tag36h11,
    #[serde(rename = "tagStandard41h12")]
    TagStandard41h12,
}

impl TagFamily {
    pub const ALL: [TagFamily; 2] = [Self::Tag36h11, Self::TagStandard41h12];

    /// The family's name as AprilTag's libraries write it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Tag36h11 => "tag36h11",
            Self::TagStandard41h12 => "tagStandard41h12",
        }
    }

    /// How many tags (ids `0..count`) the family has.
    pub fn count(self) -> u32 {
        match self {
            Self::Tag36h11 => 587,
            Self::TagStandard41h12 => 2115,
        }
    }

    /// A family from its name (`tag36h11`, `tagStandard41h12`; case is ignored).
    pub fn parse(text: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|f| f.name().eq_ignore_ascii_case(text.trim()))
    }
}

impl std::fmt::Display for TagFamily {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An AprilTag: its family and id, its size (the edge of the black square, metres, as
/// AprilTag's pose estimation takes it) and where it is stuck. The tag's frame has +z out of
/// its printed face, +x to its right and +y up as it is read; its centre is the origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tag {
    pub family: TagFamily,
    pub id: u32,
    pub size: f64,
    /// On an object: the tag in the object's frame (default: face up, centred on the top
    /// face; a container says where, its top being open). On the table: the tag in the world.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<Pose>,
}

impl Tag {
    /// The tag's place in its object's frame: its pose, else centred on the top face.
    pub fn on_object(&self, object: &SceneObject) -> nalgebra::Isometry3<f64> {
        match &self.pose {
            Some(p) => p.isometry(),
            None => nalgebra::Isometry3::translation(0.0, 0.0, 0.5 * object.size[2]),
        }
    }
}

impl SceneObject {
    /// The wall and bottom thickness of a hollow object (a container, or one that holds
    /// something): 8 mm, thinner for small objects. The simulator builds it so; the planner
    /// grasps a wide container by this wall.
    pub fn wall_m(&self) -> f64 {
        0.008_f64
            .min(0.2 * self.size[0].min(self.size[1]))
            .min(0.4 * self.size[2])
    }
}

fn default_mass() -> f64 {
    0.2
}

impl SceneObject {
    /// The name steps use: the instance name, else the class.
    pub fn name(&self) -> &str {
        self.instance.as_deref().unwrap_or(&self.class)
    }
}

/// A condition a task must meet at its end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Goal {
    /// The object rests inside the region.
    InRegion { object: String, region: String },
    /// The object rests on top of another (`put juice tray`).
    On { object: String, support: String },
    /// At least `min_share` of the contents of `from` ended up inside `into`.
    Poured {
        from: String,
        into: String,
        min_share: f64,
    },
}

/// A task of the scene: its correct steps and what success means.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    pub name: String,
    /// The correct steps, `put bowl, pour cereal bowl, pour milk bowl`.
    pub steps: String,
    pub goals: Vec<Goal>,
}

/// A whole scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub format: String,
    pub name: String,
    pub table: Region3,
    #[serde(default)]
    pub regions: Vec<Region>,
    pub robot: RobotPlacement,
    pub objects: Vec<SceneObject>,
    #[serde(default)]
    pub tasks: Vec<Task>,
    /// AprilTags fixed on the table at known places: from them a camera's pose is found.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tags: Vec<Tag>,
}

/// A scene file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: {}{message}", path.display(), if json_path.is_empty() { String::new() } else { format!("{json_path}: ") })]
    Invalid {
        path: PathBuf,
        json_path: String,
        message: String,
    },
}

impl Scene {
    /// Reads and checks a scene file against the vocabulary (object classes are nouns).
    pub fn load(path: &Path, vocab: &Vocabulary) -> Result<Self, SceneError> {
        let text = read_text(path, crate::limits::SCENE)?;
        Self::from_json(&text, path, vocab)
    }

    /// Parses scene JSON; `path` names it in errors.
    pub fn from_json(text: &str, path: &Path, vocab: &Vocabulary) -> Result<Self, SceneError> {
        let scene: Scene = parse_json(text).map_err(|e| SceneError::Invalid {
            path: path.to_path_buf(),
            json_path: e.json_path,
            message: e.message,
        })?;
        scene
            .check(vocab)
            .map_err(|(json_path, message)| SceneError::Invalid {
                path: path.to_path_buf(),
                json_path,
                message,
            })?;
        Ok(scene)
    }

    /// The scene as it is written to a file at `to`, having been read from `from`: the robot's
    /// URDF named relative to the new file's folder.
    pub fn rebased(&self, from: &Path, to: &Path) -> Scene {
        let mut out = self.clone();
        if let Some(urdf) = self.robot_urdf(from) {
            let folder = crate::paths::folder_of(to);
            out.robot.urdf = crate::paths::relative_to(&urdf, folder)
                .to_string_lossy()
                .replace('\\', "/");
        }
        out
    }

    /// Writes the scene as pretty JSON, atomically.
    pub fn save(&self, path: &Path) -> Result<(), FileError> {
        crate::fsutil::write_json(path, self)
    }

    /// The object a step names: by instance name, else by class (the first of that class).
    pub fn object(&self, name: &str) -> Option<&SceneObject> {
        self.object_index(name).map(|i| &self.objects[i])
    }

    /// The index of the object a name means: an instance name, else the first of a class.
    pub fn object_index(&self, name: &str) -> Option<usize> {
        self.objects
            .iter()
            .position(|o| o.instance.as_deref() == Some(name))
            .or_else(|| self.objects.iter().position(|o| o.class == name))
    }

    /// The height of the table top (world z).
    pub fn table_top(&self) -> f64 {
        self.table.center[2] + 0.5 * self.table.size[2]
    }

    pub fn region(&self, name: &str) -> Option<&Region> {
        self.regions.iter().find(|r| r.name == name)
    }

    pub fn task(&self, name: &str) -> Option<&Task> {
        self.tasks.iter().find(|t| t.name == name)
    }

    /// The URDF path of the robot, resolved against the scene's folder (`None` for `builtin`).
    pub fn robot_urdf(&self, scene_path: &Path) -> Option<PathBuf> {
        (self.robot.urdf != "builtin").then(|| {
            scene_path
                .parent()
                .unwrap_or(Path::new("."))
                .join(&self.robot.urdf)
        })
    }

    /// Objects that overlap (physics pushes them apart): a problem that does not stop a scene
    /// from loading but makes a task unlikely to work (`motion::workbench::warnings` adds
    /// the robot's reach).
    pub fn overlaps(&self) -> Vec<String> {
        let mut out = Vec::new();
        let boxes: Vec<([f64; 3], [f64; 3])> = self
            .objects
            .iter()
            .map(|o| {
                let iso = o.pose.isometry();
                let r = iso.rotation.to_rotation_matrix();
                let half = nalgebra::Vector3::from(o.size) * 0.5;
                let ext: Vec<f64> = (0..3)
                    .map(|i| (0..3).map(|j| r[(i, j)].abs() * half[j]).sum())
                    .collect();
                let c = iso.translation.vector;
                ([c.x, c.y, c.z], [ext[0], ext[1], ext[2]])
            })
            .collect();
        for i in 0..self.objects.len() {
            for j in i + 1..self.objects.len() {
                let (a, b) = (&boxes[i], &boxes[j]);
                let depth = (0..3)
                    .map(|k| a.1[k] + b.1[k] - (a.0[k] - b.0[k]).abs())
                    .fold(f64::INFINITY, f64::min);
                // Something standing inside a container overlaps its box by design.
                let nested = |outer: usize, inner: usize| {
                    let (o, n, b) = (&self.objects[outer], &boxes[inner], &boxes[outer]);
                    let wall = o.wall_m();
                    o.container
                        && n.0[2] - n.1[2] >= b.0[2] - b.1[2] + wall - 1e-3
                        && (0..2).all(|k| (n.0[k] - b.0[k]).abs() + n.1[k] <= b.1[k] - wall + 1e-6)
                };
                if depth > 0.002 && !nested(i, j) && !nested(j, i) {
                    out.push(format!(
                        "objects '{}' and '{}' overlap by {:.1} cm",
                        self.objects[i].name(),
                        self.objects[j].name(),
                        100.0 * depth
                    ));
                }
            }
        }
        out
    }

    /// Every tag of the scene with where it is written: the table's (`tags[i]`), then the
    /// objects' (`objects[i].tag`).
    pub fn all_tags(&self) -> Vec<(String, &Tag)> {
        let table = self
            .tags
            .iter()
            .enumerate()
            .map(|(i, t)| (format!("tags[{i}]"), t));
        let objects = self
            .objects
            .iter()
            .enumerate()
            .filter_map(|(i, o)| o.tag.as_ref().map(|t| (format!("objects[{i}].tag"), t)));
        table.chain(objects).collect()
    }

    /// What carries the tag `family`/`id`: `Some(None)` the table, `Some(Some(i))` object `i`.
    pub fn tag_owner(&self, family: TagFamily, id: u32) -> Option<Option<usize>> {
        if self.tags.iter().any(|t| t.family == family && t.id == id) {
            return Some(None);
        }
        self.objects
            .iter()
            .position(|o| o.tag.is_some_and(|t| t.family == family && t.id == id))
            .map(Some)
    }

    fn check_tags(&self) -> Result<(), (String, String)> {
        let finite = |p: &Pose| p.xyz.iter().chain(&p.rpy).all(|x| x.is_finite());
        let mut seen: std::collections::HashMap<(TagFamily, u32), String> = Default::default();
        for (at, t) in self.all_tags() {
            if t.id >= t.family.count() {
                return Err((
                    format!("{at}.id"),
                    format!(
                        "{} has ids 0 to {}, not {}",
                        t.family,
                        t.family.count() - 1,
                        t.id
                    ),
                ));
            }
            if !(t.size.is_finite() && t.size > 0.0 && t.size <= 2.0) {
                return Err((
                    format!("{at}.size"),
                    format!(
                        "a tag's size is its black square's edge in metres (0 to 2), not {}",
                        t.size
                    ),
                ));
            }
            if t.pose.as_ref().is_some_and(|p| !finite(p)) {
                return Err((format!("{at}.pose"), "every number must be finite".into()));
            }
            if let Some(first) = seen.insert((t.family, t.id), at.clone()) {
                return Err((
                    at,
                    format!(
                        "tag {} {} is also at {first}: every tag must be unique",
                        t.family, t.id
                    ),
                ));
            }
        }
        for (i, t) in self.tags.iter().enumerate() {
            if t.pose.is_none() {
                return Err((
                    format!("tags[{i}].pose"),
                    "a table tag says where it is (its pose in the world)".into(),
                ));
            }
        }
        for (i, o) in self.objects.iter().enumerate() {
            if o.container && o.tag.is_some_and(|t| t.pose.is_none()) {
                return Err((
                    format!("objects[{i}].tag.pose"),
                    "a container's top is open: say where its tag is stuck".into(),
                ));
            }
        }
        Ok(())
    }

    fn check(&self, vocab: &Vocabulary) -> Result<(), (String, String)> {
        let err = |p: String, m: String| Err((p, m));
        if self.format != SCENE_FORMAT {
            return err(
                "format".into(),
                format!(
                    "unsupported scene format '{}' (this version of sous reads '{SCENE_FORMAT}')",
                    self.format
                ),
            );
        }
        let positive = |v: &[f64; 3]| v.iter().all(|x| x.is_finite() && *x > 0.0);
        let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
        if !positive(&self.table.size) || !finite(&self.table.center) {
            return err(
                "table".into(),
                "the size must be positive and every number finite".into(),
            );
        }
        let max = crate::limits::SCENE_ITEMS;
        for (field, n) in [
            ("regions", self.regions.len()),
            ("objects", self.objects.len()),
            ("tasks", self.tasks.len()),
        ] {
            if n > max {
                return err(
                    field.into(),
                    format!("{n} of them, more than a scene may have ({max})"),
                );
            }
        }
        for (name, l) in &self.robot.joint_limits {
            for (key, v) in [
                ("max_acceleration", l.max_acceleration),
                ("max_jerk", l.max_jerk),
            ] {
                if v.is_some_and(|v| !(v.is_finite() && v > 0.0)) {
                    return err(
                        format!("robot.joint_limits.{name}.{key}"),
                        "must be a positive number".into(),
                    );
                }
            }
        }
        let mut region_names = std::collections::HashSet::new();
        for (i, r) in self.regions.iter().enumerate() {
            if !positive(&r.size) || !finite(&r.center) {
                return err(
                    format!("regions[{i}]"),
                    "the size must be positive and every number finite".into(),
                );
            }
            if !region_names.insert(r.name.as_str()) {
                return err(
                    format!("regions[{i}].name"),
                    format!("region '{}' is defined twice", r.name),
                );
            }
        }
        if !finite(&self.robot.base.xyz) || !finite(&self.robot.base.rpy) {
            return err("robot.base".into(), "every number must be finite".into());
        }
        let mut names = std::collections::HashSet::new();
        for (i, o) in self.objects.iter().enumerate() {
            let at = |f: &str| format!("objects[{i}].{f}");
            if let Err(e) = vocab.noun(&o.class) {
                return err(at("class"), e.to_string());
            }
            if vocab.noun(&o.class).is_ok_and(|c| c.key != o.class) {
                return err(
                    at("class"),
                    format!(
                        "write the class key '{}', not '{}'",
                        vocab.noun(&o.class).map(|c| c.key.as_str()).unwrap_or(""),
                        o.class
                    ),
                );
            }
            if o.instance
                .as_deref()
                .is_some_and(|n| n.trim().is_empty() || n.contains(char::is_whitespace))
            {
                return err(
                    at("instance"),
                    "an instance name is one word, like juice:orange".into(),
                );
            }
            if !names.insert(o.name().to_string()) && o.instance.is_some() {
                return err(
                    at("instance"),
                    format!("two objects are named '{}'", o.name()),
                );
            }
            let valid = positive(&o.size)
                && finite(&o.pose.xyz)
                && finite(&o.pose.rpy)
                && o.mass_kg.is_finite()
                && o.mass_kg > 0.0;
            if !valid {
                return err(
                    format!("objects[{i}]"),
                    "size and mass must be positive and every number finite".into(),
                );
            }
            if o.graspable && o.grasp.is_none() {
                return err(
                    at("grasp"),
                    "a graspable object says how it is grasped: \"top\" or \"side\"".into(),
                );
            }
            if let Some(c) = &o.contents {
                if let Err(e) = vocab.noun(&c.class) {
                    return err(at("contents.class"), e.to_string());
                }
                if c.particles == 0 {
                    return err(at("contents.particles"), "at least one particle".into());
                }
                let max = crate::limits::PARTICLES;
                if c.particles as usize > max {
                    return err(
                        at("contents.particles"),
                        format!(
                            "{} particles, more than the simulator takes in one container ({max})",
                            c.particles
                        ),
                    );
                }
            }
            if let Some(r) = &o.place_region
                && self.region(r).is_none()
            {
                return err(at("place_region"), format!("no region '{r}'"));
            }
        }
        self.check_tags()?;
        for (i, t) in self.tasks.iter().enumerate() {
            if let Err(e) = crate::steps::parse_steps(&t.steps, vocab) {
                return err(format!("tasks[{i}].steps"), e.to_string());
            }
            for (k, g) in t.goals.iter().enumerate() {
                let at = format!("tasks[{i}].goals[{k}]");
                let need = |name: &str| {
                    self.object(name)
                        .map(|_| ())
                        .ok_or_else(|| (at.clone(), format!("no object '{name}' in the scene")))
                };
                match g {
                    Goal::InRegion { object, region } => {
                        need(object)?;
                        if self.region(region).is_none() {
                            return err(at, format!("no region '{region}'"));
                        }
                    }
                    Goal::On { object, support } => {
                        need(object)?;
                        need(support)?;
                    }
                    Goal::Poured {
                        from,
                        into,
                        min_share,
                    } => {
                        need(from)?;
                        need(into)?;
                        if !(0.0..=1.0).contains(min_share) {
                            return err(
                                at,
                                format!("min_share must be between 0 and 1, got {min_share}"),
                            );
                        }
                        if self.object(from).is_some_and(|o| o.contents.is_none()) {
                            return err(at, format!("'{from}' holds nothing to pour"));
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kitchen() -> String {
        std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/kitchen.json"),
        )
        .unwrap()
    }

    #[test]
    fn the_bundled_kitchen_holds_the_three_tasks() {
        let path = Path::new("assets/scenes/kitchen.json");
        for vocab in [
            Vocabulary::epic100(),
            Vocabulary::kitchen(),
            Vocabulary::load_epic(
                &Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/vocab/epic100"),
            )
            .unwrap(),
        ] {
            let scene = Scene::from_json(&kitchen(), path, &vocab).unwrap();
            for task in ["cereal", "coffee", "drinks"] {
                assert!(scene.task(task).is_some(), "{task}");
            }
            assert_eq!(scene.object("juice:apple").unwrap().pose.xyz[1], 0.2);
            assert_eq!(scene.object("juice").unwrap().name(), "juice:orange");
            assert!(
                scene
                    .region("workbench")
                    .unwrap()
                    .area()
                    .contains(scene.object("bowl").unwrap().pose.xyz)
            );
            assert_eq!(
                scene.robot_urdf(path),
                Some(PathBuf::from("assets/scenes/../robots/sous_arm.urdf"))
            );
        }
    }

    #[test]
    fn bad_scenes_name_the_field() {
        let vocab = Vocabulary::epic100();
        let good = kitchen();
        let cases = [
            (good.replace("\"class\": \"bowl\"", "\"class\": \"bowel\""), "objects[0].class: unknown noun 'bowel'"),
            (good.replace("\"place_region\": \"workbench\", \"tag\": { \"family\": \"tag36h11\", \"id\": 11", "\"place_region\": \"nowhere\", \"tag\": { \"family\": \"tag36h11\", \"id\": 11"), "objects[1].place_region: no region 'nowhere'"),
            (good.replace("\"support\": \"tray\" },", "\"support\": \"plate\" },"), "tasks[2].goals[0]: no object 'plate'"),
            (good.replace("\"min_share\": 0.5 },\n        { \"type\": \"poured\", \"from\": \"milk\", \"into\": \"bowl\"", "\"min_share\": 5 },\n        { \"type\": \"poured\", \"from\": \"milk\", \"into\": \"bowl\""), "tasks[0].goals[1]: min_share"),
            (good.replace("sous.scene/1", "sous.scene/2"), "format: unsupported"),
            (good.replace("\"grasp\": \"top\", \"container\": true, \"place_region\": \"workbench\",\n      \"tag\": { \"family\": \"tag36h11\", \"id\": 10", "\"container\": true, \"place_region\": \"workbench\",\n      \"tag\": { \"family\": \"tag36h11\", \"id\": 10"), "objects[0].grasp"),
            (good.replace("\"id\": 12, \"size\": 0.05", "\"id\": 11, \"size\": 0.05"), "objects[2].tag: tag tag36h11 11 is also at objects[1].tag"),
            (good.replace("\"id\": 12, \"size\": 0.05", "\"id\": 3, \"size\": 0.05"), "objects[2].tag: tag tag36h11 3 is also at tags[3]"),
            (good.replace("\"id\": 12, \"size\": 0.05", "\"id\": 12, \"size\": 0.0"), "objects[2].tag.size"),
            (good.replace("\"id\": 10, \"size\": 0.06, \"pose\": { \"xyz\": [0.0, 0.0, -0.026] } }", "\"id\": 10, \"size\": 0.06 }"), "objects[0].tag.pose: a container's top is open"),
            (good.replace("{ \"family\": \"tag36h11\", \"id\": 1, \"size\": 0.06, \"pose\": { \"xyz\": [0.2, 0.6, 0.0] } }", "{ \"family\": \"tag36h11\", \"id\": 1, \"size\": 0.06 }"), "tags[1].pose: a table tag says where it is"),
            (good.replace("\"family\": \"tag36h11\", \"id\": 2,", "\"family\": \"tagStandard41h12\", \"id\": 2115,"), "tags[2].id: tagStandard41h12 has ids 0 to 2114, not 2115"),
            (good.replace("\"steps\": \"pour coffee cup, pour milk cup\"", "\"steps\": \"pour\""), "tasks[1].steps"),
            (good.replace("\"shape\": \"cylinder\", \"size\": [0.14", "\"shape\": \"cone\", \"size\": [0.14"), "objects[0].shape"),
        ];
        for (text, expected) in cases {
            assert_ne!(text, good, "the case for {expected} changed nothing");
            let err = Scene::from_json(&text, Path::new("k.json"), &vocab)
                .unwrap_err()
                .to_string();
            assert!(
                err.starts_with("k.json: ") && err.contains(expected),
                "{err} should contain {expected}"
            );
        }
    }
}
