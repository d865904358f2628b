//! The kinematic model of a robot, read from URDF (through urdf-rs): links, joints (revolute,
//! continuous, prismatic, fixed, with mimic joints), and the visuals of every link.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::fsutil::FileError;

/// A URDF that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: not a valid URDF: {message}", path.display())]
    Urdf { path: PathBuf, message: String },
    #[error("{}: {element}: {message}", path.display())]
    Invalid {
        path: PathBuf,
        element: String,
        message: String,
    },
    #[error("{0}")]
    Argument(String),
}

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JointKind {
    Revolute,
    Continuous,
    Prismatic,
    Fixed,
    /// Six degrees of freedom (a mobile base, a flying robot). Loaded and shown at its
    /// origin; sous does not plan with it.
    Floating,
    /// Motion in a plane. Loaded and shown at its origin; sous does not plan with it.
    Planar,
    /// A ball joint (pybullet's extension). Loaded and shown at its origin; sous does not
    /// plan with it.
    Spherical,
}

impl JointKind {
    /// Whether sous moves this joint when it plans (revolute, continuous, prismatic).
    pub fn is_planned(self) -> bool {
        matches!(
            self,
            JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic
        )
    }
}

/// A joint that copies another: `q = multiplier * q_master + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mimic {
    /// The joint copied; `None` when the URDF names one that does not exist or does not move
    /// (a fixed or mimic joint): the joint then holds `offset`, as yourdfpy does.
    pub master: Option<usize>,
    pub multiplier: f64,
    pub offset: f64,
}

/// One joint of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    pub parent: usize,
    pub child: usize,
    /// The joint frame in the parent link's frame.
    pub origin: Isometry3<f64>,
    /// The axis in the joint frame (unit length).
    pub axis: Unit<Vector3<f64>>,
    /// Position limits (lower, upper); none for continuous joints.
    pub limits: Option<(f64, f64)>,
    pub velocity_limit: Option<f64>,
    pub mimic: Option<Mimic>,
}

impl Joint {
    /// The joint's motion for value `q` (a rotation about or a shift along its axis).
    pub fn motion(&self, q: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Revolute | JointKind::Continuous => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&self.axis, q),
            ),
            JointKind::Prismatic => Isometry3::from_parts(
                Translation3::from(self.axis.into_inner() * q),
                UnitQuaternion::identity(),
            ),
            JointKind::Fixed | JointKind::Floating | JointKind::Planar | JointKind::Spherical => {
                Isometry3::identity()
            }
        }
    }
}

/// The shape of a visual.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Box {
        size: [f64; 3],
    },
    Cylinder {
        radius: f64,
        length: f64,
    },
    Capsule {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    /// A mesh file: `path` is resolved against the URDF folder and the package paths; `None`
    /// when it could not be found.
    Mesh {
        filename: String,
        path: Option<PathBuf>,
        scale: [f64; 3],
    },
}

/// A visual of a link, in the link's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Visual {
    pub origin: Isometry3<f64>,
    pub shape: Shape,
    pub rgba: Option<[f64; 4]>,
}

/// One link of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    pub name: String,
    /// The joint whose child this link is (none for the root).
    pub parent_joint: Option<usize>,
    pub visuals: Vec<Visual>,
}

/// A robot: a tree of links joined by joints, rooted at one link (the world frame).
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    pub name: String,
    pub links: Vec<Link>,
    pub joints: Vec<Joint>,
    /// The root link; `None` for a URDF without links (a pybullet deformable body).
    pub root: Option<usize>,
    /// Joints ordered parents first.
    order: Vec<usize>,
    /// The joints that are moved directly (not fixed, not mimic), in URDF order.
    active: Vec<usize>,
    link_index: HashMap<String, usize>,
    joint_index: HashMap<String, usize>,
}

pub use crate::geometry::pose_from_xyz_rpy;

/// Resolves a mesh file name: `package://pkg/rest` against the package paths (`P/pkg/rest`,
/// or `P/rest` when P itself is the package), `file://` and plain paths against the URDF folder.
pub fn resolve_mesh(filename: &str, urdf_dir: &Path, package_paths: &[PathBuf]) -> Option<PathBuf> {
    if let Some(rest) = filename.strip_prefix("package://") {
        let (pkg, path) = rest.split_once('/').unwrap_or((rest, ""));
        for base in package_paths {
            let candidates = [base.join(pkg).join(path), base.join(path)];
            let is_pkg = base.file_name().is_some_and(|n| n == pkg);
            for (i, c) in candidates.into_iter().enumerate() {
                // `package://p/../../etc/shadow` stays inside the package folder it names.
                if (i == 0 || is_pkg)
                    && c.is_file()
                    && (crate::paths::allow_outside() || crate::paths::resolves_inside(&c, base))
                {
                    return Some(c);
                }
            }
        }
        return None;
    }
    let plain = filename.strip_prefix("file://").unwrap_or(filename);
    let p = Path::new(plain);
    let full = if p.is_absolute() {
        p.to_path_buf()
    } else {
        urdf_dir.join(p)
    };
    if !full.is_file() {
        if full.exists() {
            tracing::warn!(
                "{}: the mesh '{}' is a folder, FIFO or device, not a regular file, and is not read",
                urdf_dir.display(),
                crate::fsutil::excerpt(filename)
            );
        }
        return None;
    }
    if !mesh_inside(&full, urdf_dir) {
        tracing::warn!(
            "{}: the mesh '{}' lies outside the robot's folder and is not read (--allow-outside reads it)",
            urdf_dir.display(),
            crate::fsutil::excerpt(filename)
        );
        return None;
    }
    Some(full)
}

/// Whether a mesh named by path (not `package://`) lies where a robot's files may: in the
/// URDF's folder tree, in the package around it (the nearest folder above holding a ROS
/// `package.xml`), or in the folder above a `urdf/` folder (`robot/urdf/arm.urdf` naming
/// `../meshes/link.stl`); links followed. A URDF from elsewhere cannot get `/etc/shadow`
/// opened as a mesh. `--allow-outside` lifts the rule.
fn mesh_inside(mesh: &Path, urdf_dir: &Path) -> bool {
    if crate::paths::allow_outside() {
        return true;
    }
    // A URDF named by a bare file name is in the current folder.
    let urdf_dir = if urdf_dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        urdf_dir
    };
    let Some(dir) = crate::paths::canonical(urdf_dir) else {
        return false;
    };
    let mut roots = vec![dir.clone()];
    if dir
        .file_name()
        .is_some_and(|n| n == "urdf" || n == "robots")
        && let Some(up) = dir.parent()
    {
        roots.push(up.to_path_buf());
    }
    if let Some(package) = dir
        .ancestors()
        .take(6)
        .find(|a| a.join("package.xml").is_file())
    {
        roots.push(package.to_path_buf());
    }
    roots
        .iter()
        .any(|root| crate::paths::resolves_inside(mesh, root))
}

/// Refuses XML nested deeper than `max_depth` before urdf-rs parses it recursively (a deep
/// file would overflow its stack). Syntax errors are left to urdf-rs, which names them.
pub(super) fn check_depth(text: &str, max_depth: usize) -> Result<(), String> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(text);
    let mut depth = 0usize;
    loop {
        match reader.read_event() {
            Ok(Event::Start(_)) => {
                depth += 1;
                if depth > max_depth {
                    return Err(format!(
                        "elements nested more than {max_depth} deep (at byte {}); a URDF needs far fewer",
                        reader.buffer_position()
                    ));
                }
            }
            Ok(Event::End(_)) => depth = depth.saturating_sub(1),
            Ok(Event::Eof) | Err(_) => return Ok(()),
            Ok(_) => {}
        }
    }
}

impl Robot {
    /// The name of the root link (the frame its trajectories are in); empty without one.
    pub fn root_frame(&self) -> String {
        self.root
            .map(|r| self.links[r].name.clone())
            .unwrap_or_default()
    }

    /// Reads a URDF file; meshes are looked up beside it and under `package_paths`.
    pub fn load(path: &Path, package_paths: &[PathBuf]) -> Result<Self, RobotError> {
        let text = crate::fsutil::read_text(path, crate::limits::URDF)?;
        let dir = path
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        Self::from_urdf_str(&text, path, &dir, package_paths)
    }

    /// Parses URDF text; `path` names it in errors, `dir` is where relative meshes live.
    pub fn from_urdf_str(
        text: &str,
        path: &Path,
        dir: &Path,
        package_paths: &[PathBuf],
    ) -> Result<Self, RobotError> {
        check_depth(text, crate::limits::XML_DEPTH).map_err(|message| RobotError::Urdf {
            path: path.to_path_buf(),
            message,
        })?;
        let text = super::normalize::normalize(text);
        let urdf = urdf_rs::read_from_string(&text).map_err(|e| RobotError::Urdf {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let invalid = |element: String, message: String| RobotError::Invalid {
            path: path.to_path_buf(),
            element,
            message,
        };
        if urdf.name.trim().is_empty() {
            return Err(invalid(
                "robot".into(),
                "it has no name (<robot name=\"...\">), which URDF requires".into(),
            ));
        }
        if urdf.links.is_empty() {
            return Err(invalid(
                "robot".into(),
                "it has no link (urdfdom refuses such a file too)".into(),
            ));
        }
        let finite = |element: &str, what: &str, values: &[f64]| {
            if values.iter().all(|v| v.is_finite()) {
                Ok(())
            } else {
                Err(invalid(
                    element.to_string(),
                    format!("its {what} must be finite numbers, got {values:?}"),
                ))
            }
        };
        for l in &urdf.links {
            for v in &l.visual {
                let element = format!("link '{}'", l.name);
                finite(&element, "visual origin", &v.origin.xyz.0)?;
                finite(&element, "visual origin", &v.origin.rpy.0)?;
            }
        }
        for j in &urdf.joints {
            let element = format!("joint '{}'", j.name);
            finite(&element, "origin xyz", &j.origin.xyz.0)?;
            finite(&element, "origin rpy", &j.origin.rpy.0)?;
            finite(&element, "axis", &j.axis.xyz.0)?;
        }
        let max_links = crate::limits::ROBOT_LINKS;
        if urdf.links.len() > max_links {
            return Err(invalid(
                "robot".into(),
                format!(
                    "{} links, more than sous plans for ({max_links})",
                    urdf.links.len()
                ),
            ));
        }
        let mut link_index = HashMap::new();
        let mut links = Vec::with_capacity(urdf.links.len());
        for l in &urdf.links {
            if link_index.insert(l.name.clone(), links.len()).is_some() {
                return Err(invalid(
                    format!("link '{}'", l.name),
                    "the name is used twice".into(),
                ));
            }
            let visuals = l
                .visual
                .iter()
                .map(|v| {
                    let shape = match &v.geometry {
                        urdf_rs::Geometry::Box { size } => Shape::Box { size: size.0 },
                        urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder {
                            radius: *radius,
                            length: *length,
                        },
                        urdf_rs::Geometry::Capsule { radius, length } => Shape::Capsule {
                            radius: *radius,
                            length: *length,
                        },
                        urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius: *radius },
                        urdf_rs::Geometry::Mesh { filename, scale } => Shape::Mesh {
                            filename: filename.clone(),
                            path: resolve_mesh(filename, dir, package_paths),
                            scale: scale.as_ref().map_or([1.0; 3], |s| s.0),
                        },
                    };
                    Visual {
                        origin: pose_from_xyz_rpy(v.origin.xyz.0, v.origin.rpy.0),
                        shape,
                        // A visual's material gives its colour inline or names one of the
                        // robot's top-level materials.
                        rgba: v.material.as_ref().and_then(|m| {
                            m.color.as_ref().map(|c| c.rgba.0).or_else(|| {
                                urdf.materials
                                    .iter()
                                    .find(|n| n.name == m.name)
                                    .and_then(|n| n.color.as_ref())
                                    .map(|c| c.rgba.0)
                            })
                        }),
                    }
                })
                .collect();
            links.push(Link {
                name: l.name.clone(),
                parent_joint: None,
                visuals,
            });
        }
        let mut joint_index = HashMap::new();
        let mut joints = Vec::with_capacity(urdf.joints.len());
        for j in &urdf.joints {
            let element = format!("joint '{}'", j.name);
            if joint_index.insert(j.name.clone(), joints.len()).is_some() {
                return Err(invalid(element, "the name is used twice".into()));
            }
            let link = |name: &str, role: &str| {
                link_index.get(name).copied().ok_or_else(|| {
                    invalid(
                        element.clone(),
                        format!("its {role} link '{name}' does not exist"),
                    )
                })
            };
            let parent = link(&j.parent.link, "parent")?;
            let child = link(&j.child.link, "child")?;
            let kind = match &j.joint_type {
                urdf_rs::JointType::Revolute => JointKind::Revolute,
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                urdf_rs::JointType::Floating => JointKind::Floating,
                urdf_rs::JointType::Planar => JointKind::Planar,
                urdf_rs::JointType::Spherical => JointKind::Spherical,
            };
            // Only a joint that moves along or about its axis needs one: ROS tools ignore
            // the axis of the others (fixed joints written with `<axis xyz="0 0 0"/>`).
            let axis = Vector3::from(j.axis.xyz.0);
            let axis = match Unit::try_new(axis, 1e-12) {
                Some(a) => a,
                None if !kind.is_planned() => Vector3::x_axis(),
                None => return Err(invalid(element.clone(), "the axis is zero".into())),
            };
            let (lower, upper) = (j.limit.lower, j.limit.upper);
            let limits = match kind {
                JointKind::Revolute | JointKind::Prismatic if lower < upper => Some((lower, upper)),
                _ => None,
            };
            if !(lower.is_finite() && upper.is_finite()) {
                return Err(invalid(element, "the limits must be finite".into()));
            }
            if links[child].parent_joint.is_some() {
                return Err(invalid(
                    element,
                    format!(
                        "link '{}' already has a parent joint: the links do not form a tree",
                        j.child.link
                    ),
                ));
            }
            links[child].parent_joint = Some(joints.len());
            joints.push(Joint {
                name: j.name.clone(),
                kind,
                parent,
                child,
                origin: pose_from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0),
                axis,
                limits,
                velocity_limit: (j.limit.velocity > 0.0).then_some(j.limit.velocity),
                mimic: None,
            });
        }
        for (i, j) in urdf.joints.iter().enumerate() {
            if let Some(m) = &j.mimic {
                // A master that is missing, does not move, or is itself a mimic joint: the
                // joint holds its offset (yourdfpy reads such files the same way).
                let master = joint_index.get(&m.joint).copied().filter(|&k| {
                    k != i && urdf.joints[k].mimic.is_none() && joints[k].kind.is_planned()
                });
                if master.is_none() {
                    tracing::debug!(
                        "{}: joint '{}' mimics '{}', which does not exist or does not move: it holds its offset",
                        path.display(),
                        j.name,
                        m.joint
                    );
                }
                joints[i].mimic = Some(Mimic {
                    master,
                    multiplier: m.multiplier.unwrap_or(1.0),
                    offset: m.offset.unwrap_or(0.0),
                });
            }
        }
        let roots: Vec<usize> = (0..links.len())
            .filter(|&l| links[l].parent_joint.is_none())
            .collect();
        let root = match roots.as_slice() {
            [r] => Some(*r),
            [] if links.is_empty() => None,
            [] => {
                return Err(invalid(
                    "robot".into(),
                    "every link has a parent joint: the joints form a cycle".into(),
                ));
            }
            many => {
                let names: Vec<&str> = many.iter().map(|&l| links[l].name.as_str()).collect();
                return Err(invalid(
                    "robot".into(),
                    format!(
                        "more than one root link ({}); the links must form one tree",
                        names.join(", ")
                    ),
                ));
            }
        };
        // Order joints parents first; links that cannot be reached from the root sit on a cycle.
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
        for (i, j) in joints.iter().enumerate() {
            children[j.parent].push(i);
        }
        let mut order = Vec::with_capacity(joints.len());
        let mut stack: Vec<usize> = root.into_iter().collect();
        while let Some(l) = stack.pop() {
            for &j in children[l].iter().rev() {
                order.push(j);
                stack.push(joints[j].child);
            }
        }
        if order.len() != joints.len() {
            let stuck = joints
                .iter()
                .enumerate()
                .find(|(i, _)| !order.contains(i))
                .map_or("", |(_, j)| j.name.as_str());
            return Err(invalid(
                format!("joint '{stuck}'"),
                "it is on a cycle, not reachable from the root".into(),
            ));
        }
        let active: Vec<usize> = (0..joints.len())
            .filter(|&i| joints[i].kind.is_planned() && joints[i].mimic.is_none())
            .collect();
        // Inverse kinematics solves for every moving joint between the root and the tool.
        let mut moving = vec![0usize; links.len()];
        for &j in &order {
            let joint = &joints[j];
            moving[joint.child] = moving[joint.parent] + usize::from(active.contains(&j));
            if moving[joint.child] > crate::limits::CHAIN_JOINTS {
                return Err(invalid(
                    format!("link '{}'", links[joint.child].name),
                    format!(
                        "more than {} moving joints between it and the root; inverse \
                         kinematics is bounded to that many",
                        crate::limits::CHAIN_JOINTS
                    ),
                ));
            }
        }
        Ok(Self {
            name: urdf.name,
            links,
            joints,
            root,
            order,
            active,
            link_index,
            joint_index,
        })
    }

    /// The joints moved directly, in URDF order: a configuration has one value for each.
    pub fn active_joints(&self) -> &[usize] {
        &self.active
    }

    pub fn dof(&self) -> usize {
        self.active.len()
    }

    pub fn link(&self, name: &str) -> Option<usize> {
        self.link_index.get(name).copied()
    }

    pub fn joint(&self, name: &str) -> Option<usize> {
        self.joint_index.get(name).copied()
    }

    /// The joints from the root to a link, root first.
    pub fn chain(&self, link: usize) -> Vec<usize> {
        let mut chain = Vec::new();
        let mut at = link;
        while let Some(j) = self.links[at].parent_joint {
            chain.push(j);
            at = self.joints[j].parent;
        }
        chain.reverse();
        chain
    }

    /// Every joint's value for a configuration of the active joints (mimic joints follow
    /// their master, fixed joints are 0).
    pub fn joint_values(&self, q: &[f64]) -> Vec<f64> {
        let mut all = vec![0.0; self.joints.len()];
        for (&j, &v) in self.active.iter().zip(q) {
            all[j] = v;
        }
        for (j, joint) in self.joints.iter().enumerate() {
            if let Some(m) = joint.mimic {
                all[j] = match m.master {
                    Some(k) => m.multiplier * all[k] + m.offset,
                    None => m.offset,
                };
            }
        }
        all
    }

    /// Forward kinematics: the pose of every link in the root link's frame.
    pub fn forward(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let values = self.joint_values(q);
        let mut poses = vec![Isometry3::identity(); self.links.len()];
        for &j in &self.order {
            let joint = &self.joints[j];
            poses[joint.child] = poses[joint.parent] * joint.origin * joint.motion(values[j]);
        }
        poses
    }

    /// Parses `name=value,...` into a configuration; joints not named stay at 0.
    pub fn configuration(&self, text: &str) -> Result<Vec<f64>, RobotError> {
        let mut q = vec![0.0; self.dof()];
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (name, value) = part
                .split_once('=')
                .ok_or_else(|| RobotError::Argument(format!("'{part}' is not name=value")))?;
            let j = self.joint(name.trim()).ok_or_else(|| {
                let names: Vec<&str> = self
                    .active
                    .iter()
                    .map(|&j| self.joints[j].name.as_str())
                    .collect();
                RobotError::Argument(format!(
                    "no joint '{}' (joints: {})",
                    name.trim(),
                    names.join(", ")
                ))
            })?;
            let slot = self.active.iter().position(|&a| a == j).ok_or_else(|| {
                RobotError::Argument(format!(
                    "joint '{}' is fixed or a mimic joint and cannot be set",
                    name.trim()
                ))
            })?;
            let v: f64 = value
                .trim()
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    RobotError::Argument(format!(
                        "'{}' is not a number for joint '{}'",
                        value.trim(),
                        name.trim()
                    ))
                })?;
            q[slot] = v;
        }
        Ok(q)
    }

    /// Visual meshes that could not be found, as (link, file name).
    pub fn missing_meshes(&self) -> Vec<(&str, &str)> {
        self.links
            .iter()
            .flat_map(|l| {
                l.visuals.iter().filter_map(move |v| match &v.shape {
                    Shape::Mesh {
                        filename,
                        path: None,
                        ..
                    } => Some((l.name.as_str(), filename.as_str())),
                    _ => None,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod limits {
    use super::*;

    #[test]
    fn deeply_nested_xml_is_refused_before_parsing_and_a_pipe_is_not_read() {
        let deep = format!(
            "<robot name=\"r\"><link name=\"a\">{}{}</link></robot>",
            "<x>".repeat(30_000),
            "</x>".repeat(30_000)
        );
        let e = Robot::from_urdf_str(&deep, Path::new("deep.urdf"), Path::new("."), &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("deep.urdf: not a valid URDF: elements nested more than 64 deep"),
            "{e}"
        );
        // Nesting within the limit still parses.
        let fine = "<robot name=\"r\"><link name=\"a\"><visual><geometry><box size=\"1 1 1\"/></geometry></visual></link></robot>";
        Robot::from_urdf_str(fine, Path::new("ok.urdf"), Path::new("."), &[]).unwrap();
        // A folder (or pipe, or device) is refused before any read.
        let dir = tempfile::tempdir().unwrap();
        let e = Robot::load(dir.path(), &[]).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        #[cfg(unix)]
        {
            let e = Robot::load(Path::new("/dev/zero"), &[])
                .unwrap_err()
                .to_string();
            assert!(e.contains("not a regular file"), "{e}");
        }
    }
}

#[cfg(test)]
mod mesh_rule {
    use super::*;

    #[test]
    fn meshes_resolve_inside_the_robots_folders_only() {
        // A URDF named by a bare file name lies in the current folder (the crate's, in tests).
        assert!(resolve_mesh("Cargo.toml", Path::new(""), &[]).is_some());
        let dir = tempfile::tempdir().unwrap();
        let robot = dir.path().join("robot");
        std::fs::create_dir_all(robot.join("urdf")).unwrap();
        std::fs::create_dir_all(robot.join("meshes")).unwrap();
        std::fs::write(robot.join("meshes/link.stl"), b"solid x\nendsolid x\n").unwrap();
        let secret = dir.path().join("secret");
        std::fs::write(&secret, b"TOKEN").unwrap();
        let urdf_dir = robot.join("urdf");
        // `urdf/arm.urdf` naming `../meshes/link.stl`, the ROS layout.
        assert!(resolve_mesh("../meshes/link.stl", &urdf_dir, &[]).is_some());
        assert!(resolve_mesh(&secret.display().to_string(), &urdf_dir, &[]).is_none());
        assert!(resolve_mesh("../../secret", &urdf_dir, &[]).is_none());
        // package:// stays inside the package folder it resolves in.
        let packages = [dir.path().join("robot")];
        assert!(resolve_mesh("package://robot/meshes/link.stl", &urdf_dir, &packages).is_some());
        assert!(resolve_mesh("package://robot/../secret", &urdf_dir, &packages).is_none());
    }
}
