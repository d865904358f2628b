//! From a scene, its robot and a world state to a `FrameDesc`: the table on its legs, the
//! regions as tinted mats, the objects (containers open and hollow), the particles, and the
//! robot's URDF visuals at the state's joint values.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::RenderError;
use super::camera::Camera;
use super::frame::{DrawItem, FrameDesc, ItemShape, ParticleInstance};
use crate::motion::robot::{JointKind, Robot, Shape, TriangleMesh, load_mesh, pose_from_xyz_rpy};
use crate::scene::{ObjectShape, Scene, SceneObject, Tag, TagFamily};
use crate::sim::{ObjectState, WorldState};

/// How far below the table top the floor lies (a kitchen counter is about 75 cm tall).
pub const TABLE_HEIGHT_M: f64 = 0.75;
/// Wall and floor thickness of open containers.
const CONTAINER_WALL_M: f64 = 0.004;
/// The edge of the box drawn where a mesh file could not be read: small enough not to hide
/// the rest of the arm.
const PLACEHOLDER_M: f64 = 0.05;
const PLACEHOLDER_RGBA: [f32; 4] = [0.95, 0.2, 0.75, 1.0];
const ROBOT_RGBA: [f32; 4] = [0.86, 0.86, 0.84, 1.0];
const TABLE_RGBA: [f32; 4] = [0.72, 0.56, 0.40, 1.0];
const PEDESTAL_RGBA: [f32; 4] = [0.3, 0.31, 0.33, 1.0];
const LEG_RGBA: [f32; 4] = [0.45, 0.34, 0.24, 1.0];
/// Region mats cycle through these (translucent so the table grain shows through).
const MAT_RGBA: [[f32; 4]; 4] = [
    [0.25, 0.45, 0.95, 0.25],
    [0.25, 0.8, 0.4, 0.25],
    [0.95, 0.75, 0.2, 0.25],
    [0.8, 0.3, 0.8, 0.25],
];
const BACKGROUND: [f32; 4] = [0.80, 0.84, 0.89, 1.0];
/// A printed tag: white paper, black ink (sRGB).
const TAG_WHITE_RGBA: [f32; 4] = [0.96, 0.96, 0.94, 1.0];
const TAG_BLACK_RGBA: [f32; 4] = [0.04, 0.04, 0.05, 1.0];
/// How far a tag's paper and its ink stand off the surface it is stuck on (metres): enough
/// for the depth buffer to tell them apart.
const TAG_PAPER_M: f64 = 0.0004;
const TAG_INK_M: f64 = 0.0007;

/// The black cells of a tag as one mesh in the tag's frame (metres, face +z, at z = 0), and
/// the edge of the whole bitmap (its paper); made once per tag and size and shared, so the
/// renderer uploads it once.
fn tag_ink(tag: &Tag) -> Option<(Arc<TriangleMesh>, f64)> {
    type Cache = Mutex<BTreeMap<(TagFamily, u32, u64), (Arc<TriangleMesh>, f64)>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let key = (tag.family, tag.id, tag.size.to_bits());
    let mut cache = CACHE
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    if let Some(m) = cache.get(&key) {
        return Some(m.clone());
    }
    let bitmap = crate::tags::TagBitmap::new(tag.family, tag.id)?;
    let cell = tag.size / bitmap.border as f64;
    let half = 0.5 * bitmap.total as f64;
    let mut mesh = TriangleMesh {
        vertices: Vec::new(),
        normals: Vec::new(),
        triangles: Vec::new(),
    };
    for row in 0..bitmap.total {
        let mut col = 0;
        while col < bitmap.total {
            if bitmap.white(row, col) {
                col += 1;
                continue;
            }
            let start = col;
            while col < bitmap.total && !bitmap.white(row, col) {
                col += 1;
            }
            // Row 0 is the top of the tag (+y), column 0 its left (-x).
            let (x0, x1) = ((start as f64 - half) * cell, (col as f64 - half) * cell);
            let (y1, y0) = ((half - row as f64) * cell, (half - row as f64 - 1.0) * cell);
            let base = mesh.vertices.len() as u32;
            for (x, y) in [(x0, y0), (x1, y0), (x1, y1), (x0, y1)] {
                mesh.vertices.push([x as f32, y as f32, 0.0]);
                mesh.normals.push([0.0, 0.0, 1.0]);
            }
            mesh.triangles.push([base, base + 1, base + 2]);
            mesh.triangles.push([base, base + 2, base + 3]);
        }
    }
    let ink = (Arc::new(mesh), cell * bitmap.total as f64);
    cache.insert(key, ink.clone());
    Some(ink)
}

/// A tag stuck at `world_from_tag`: its white paper (the whole bitmap's square) and its ink.
fn push_tag(items: &mut Vec<DrawItem>, label: &str, tag: &Tag, world_from_tag: Isometry3<f64>) {
    let Some((ink, total)) = tag_ink(tag) else {
        return;
    };
    let lift = |z: f64| world_from_tag * Translation3::new(0.0, 0.0, z);
    items.push(DrawItem {
        label: format!("{label} tag paper"),
        shape: ItemShape::Box {
            size: [total, total, TAG_PAPER_M],
        },
        world_from_local: lift(0.5 * TAG_PAPER_M),
        rgba: TAG_WHITE_RGBA,
    });
    items.push(DrawItem {
        label: format!("{label} tag"),
        shape: ItemShape::Mesh(ink),
        world_from_local: lift(TAG_INK_M),
        rgba: TAG_BLACK_RGBA,
    });
}

/// One visual of one link, ready to be posed.
#[derive(Debug, Clone)]
struct LinkVisual {
    link: usize,
    origin: Isometry3<f64>,
    shape: ItemShape,
    rgba: [f32; 4],
}

/// The robot's visuals with their meshes read once: build it when the robot is loaded and
/// reuse it for every frame. A mesh that cannot be read becomes a small placeholder box and
/// one warning.
#[derive(Debug, Clone)]
pub struct RobotVisuals {
    visuals: Vec<LinkVisual>,
    warnings: Vec<String>,
}

impl RobotVisuals {
    /// Reads every mesh of the robot's visuals (each file once).
    pub fn new(robot: &Robot) -> Self {
        let mut loaded: BTreeMap<(PathBuf, [u64; 3]), Result<Arc<TriangleMesh>, String>> =
            BTreeMap::new();
        let mut visuals = Vec::new();
        let mut warnings = Vec::new();
        let placeholder = ItemShape::Box {
            size: [PLACEHOLDER_M; 3],
        };
        for (li, link) in robot.links.iter().enumerate() {
            for v in &link.visuals {
                let rgba = v.rgba.map_or(ROBOT_RGBA, |c| c.map(|x| x as f32));
                let shape = match &v.shape {
                    Shape::Box { size } => Some(ItemShape::Box { size: *size }),
                    Shape::Cylinder { radius, length } => Some(ItemShape::Cylinder {
                        radius: *radius,
                        length: *length,
                    }),
                    Shape::Capsule { radius, length } => Some(ItemShape::Capsule {
                        radius: *radius,
                        length: *length,
                    }),
                    Shape::Sphere { radius } => Some(ItemShape::Sphere { radius: *radius }),
                    Shape::Mesh {
                        filename,
                        path,
                        scale,
                    } => {
                        let result = match path {
                            None => Err("the file was not found".to_string()),
                            Some(p) => loaded
                                .entry((p.clone(), scale.map(f64::to_bits)))
                                .or_insert_with(|| {
                                    load_mesh(p, *scale)
                                        .map(Arc::new)
                                        .map_err(|e| e.to_string())
                                })
                                .clone(),
                        };
                        match result {
                            Ok(m) => Some(ItemShape::Mesh(m)),
                            Err(why) => {
                                warnings.push(format!(
                                    "link '{}': mesh '{filename}' cannot be drawn ({why}); a \
                                     {:.0} cm box stands in for it",
                                    link.name,
                                    PLACEHOLDER_M * 100.0
                                ));
                                None
                            }
                        }
                    }
                };
                let (shape, rgba) = match shape {
                    Some(s) => (s, rgba),
                    None => (placeholder.clone(), PLACEHOLDER_RGBA),
                };
                visuals.push(LinkVisual {
                    link: li,
                    origin: v.origin,
                    shape,
                    rgba,
                });
            }
        }
        Self { visuals, warnings }
    }

    /// The meshes that could not be read, one line per visual.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

/// The robot's resting configuration from `scene.robot.home`, in the order of
/// `robot.active_joints()` (joints not named are 0).
pub fn home_configuration(scene: &Scene, robot: &Robot) -> Result<Vec<f64>, RenderError> {
    crate::motion::workbench::home_configuration(scene, robot).map_err(RenderError::Scene)
}

/// The world before anything moved: the robot at home, the objects at their scene poses,
/// no particles poured.
pub fn initial_state(scene: &Scene, robot: &Robot) -> Result<WorldState, RenderError> {
    let q = home_configuration(scene, robot)?;
    // The gripper opening is the value of the first prismatic active joint (the fingers).
    let gripper = robot
        .active_joints()
        .iter()
        .position(|&j| robot.joints[j].kind == JointKind::Prismatic)
        .map_or(0.0, |slot| q[slot]);
    Ok(WorldState {
        t: 0.0,
        q,
        gripper,
        objects: scene
            .objects
            .iter()
            .map(|o| ObjectState::from_pose(o.name(), &scene_pose(o)))
            .collect(),
        particles: Vec::new(),
    })
}

fn scene_pose(o: &SceneObject) -> Isometry3<f64> {
    pose_from_xyz_rpy(o.pose.xyz, o.pose.rpy)
}

/// The colour of particles of a noun class (sRGB).
pub fn particle_rgba(class: &str) -> [f32; 4] {
    match class {
        "milk" => [0.96, 0.96, 0.93, 1.0],
        "coffee" => [0.30, 0.18, 0.08, 1.0],
        "cereal" => [0.86, 0.66, 0.22, 1.0],
        "juice" => [1.0, 0.55, 0.05, 1.0],
        _ => [0.6, 0.6, 0.6, 1.0],
    }
}

/// The colour of an object without `rgba` (sRGB).
pub fn object_rgba(class: &str) -> [f32; 4] {
    match class {
        "bowl" | "plate" | "cup" | "mug" => [0.9, 0.9, 0.86, 1.0],
        "milk" => [0.95, 0.95, 0.97, 1.0],
        "cereal" => [0.9, 0.6, 0.2, 1.0],
        "coffee" => [0.35, 0.2, 0.1, 1.0],
        "juice" => [1.0, 0.6, 0.1, 1.0],
        "tray" | "board" => [0.55, 0.4, 0.25, 1.0],
        _ => [0.6, 0.62, 0.66, 1.0],
    }
}

fn object_shape(o: &SceneObject) -> ItemShape {
    let [sx, sy, sz] = o.size;
    match (o.shape, o.container) {
        (ObjectShape::Box, false) => ItemShape::Box { size: o.size },
        (ObjectShape::Box, true) => ItemShape::OpenBox {
            size: o.size,
            wall: CONTAINER_WALL_M,
        },
        (ObjectShape::Cylinder, false) => ItemShape::Cylinder {
            radius: 0.5 * sx,
            length: sz,
        },
        (ObjectShape::Cylinder, true) => ItemShape::OpenCylinder {
            radius: 0.5 * sx,
            length: sz,
            wall: CONTAINER_WALL_M,
        },
        (ObjectShape::Sphere, _) => ItemShape::Sphere {
            radius: 0.5 * sx.max(sy).max(sz),
        },
    }
}

fn boxed(label: String, size: [f64; 3], centre: [f64; 3], rgba: [f32; 4]) -> DrawItem {
    DrawItem {
        label,
        shape: ItemShape::Box { size },
        world_from_local: Isometry3::from_parts(
            Translation3::new(centre[0], centre[1], centre[2]),
            UnitQuaternion::identity(),
        ),
        rgba,
    }
}

/// The frame of `state` in `scene` seen by `camera`, and what could not be drawn as asked
/// (state objects the scene lacks, scene objects without state, a joint count that does not
/// match the robot). Mesh problems are in `visuals.warnings()`, reported once.
pub fn frame_for(
    scene: &Scene,
    robot: &Robot,
    visuals: &RobotVisuals,
    state: &WorldState,
    camera: Camera,
) -> (FrameDesc, Vec<String>) {
    let mut warnings = Vec::new();
    let mut frame = FrameDesc::new(camera);
    frame.background = BACKGROUND;
    let top = scene.table_top();
    frame.grid = true;
    frame.grid_z = top - TABLE_HEIGHT_M;

    // The table and its legs, down to the floor.
    let t = &scene.table;
    frame
        .items
        .push(boxed("table".into(), t.size, t.center, TABLE_RGBA));
    let bottom = t.center[2] - 0.5 * t.size[2];
    let leg_height = bottom - frame.grid_z;
    if leg_height > 0.0 {
        let leg = 0.05f64.min(0.2 * t.size[0]).min(0.2 * t.size[1]);
        for (i, (dx, dy)) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)]
            .into_iter()
            .enumerate()
        {
            let x = t.center[0] + dx * (0.5 * t.size[0] - leg);
            let y = t.center[1] + dy * (0.5 * t.size[1] - leg);
            frame.items.push(boxed(
                format!("table leg {i}"),
                [leg, leg, leg_height],
                [x, y, bottom - 0.5 * leg_height],
                LEG_RGBA,
            ));
        }
    }

    // The robot stands on a pedestal from the floor up to its base.
    let b = &scene.robot.base;
    let pedestal = b.xyz[2] - frame.grid_z;
    if pedestal > 0.0 {
        frame.items.push(boxed(
            "robot pedestal".into(),
            [0.22, 0.22, pedestal],
            [b.xyz[0], b.xyz[1], frame.grid_z + 0.5 * pedestal],
            PEDESTAL_RGBA,
        ));
    }

    // Regions as thin mats lying on the table top.
    for (i, r) in scene.regions.iter().enumerate() {
        let thick = 0.001;
        frame.items.push(boxed(
            format!("region {}", r.name),
            [r.size[0], r.size[1], thick],
            // Lifted off the top so that the mat does not fight the table for depth.
            [r.center[0], r.center[1], top + 0.001 + 0.5 * thick],
            MAT_RGBA[i % MAT_RGBA.len()],
        ));
    }

    // Tags fixed on the table.
    for t in &scene.tags {
        if let Some(p) = &t.pose {
            push_tag(&mut frame.items, "table", t, p.isometry());
        }
    }

    // Objects at their state poses.
    for o in &scene.objects {
        let pose = match state.objects.iter().find(|s| s.name == o.name()) {
            Some(s) => s.pose(),
            None => {
                if !state.objects.is_empty() {
                    warnings.push(format!(
                        "object '{}' is not in the world state; drawn at its scene pose",
                        o.name()
                    ));
                }
                scene_pose(o)
            }
        };
        if let Some(tag) = &o.tag {
            push_tag(
                &mut frame.items,
                &format!("object {}", o.name()),
                tag,
                pose * tag.on_object(o),
            );
        }
        frame.items.push(DrawItem {
            label: format!("object {}", o.name()),
            shape: object_shape(o),
            world_from_local: pose,
            rgba: o
                .rgba
                .map_or_else(|| object_rgba(&o.class), |c| c.map(|x| x as f32)),
        });
    }
    for s in &state.objects {
        if !scene.objects.iter().any(|o| o.name() == s.name) {
            warnings.push(format!(
                "the world state has an object '{}' that the scene lacks; not drawn",
                s.name
            ));
        }
    }

    for g in &state.particles {
        let rgba = particle_rgba(&g.class);
        let radius = g.radius_m as f32;
        frame
            .particles
            .extend(g.positions.iter().map(|&position| ParticleInstance {
                position,
                radius,
                rgba,
            }));
    }

    // The robot at the state's joint values.
    let mut q = state.q.clone();
    if q.len() != robot.dof() {
        warnings.push(format!(
            "the world state has {} joint values for a robot with {} active joints; the \
             missing ones are drawn at 0",
            q.len(),
            robot.dof()
        ));
        q.resize(robot.dof(), 0.0);
    }
    let base = pose_from_xyz_rpy(b.xyz, b.rpy);
    let links = robot.forward(&q);
    for v in &visuals.visuals {
        let Some(link_pose) = links.get(v.link) else {
            continue;
        };
        let name = robot.links.get(v.link).map_or("?", |l| l.name.as_str());
        frame.items.push(DrawItem {
            label: format!("link {name}"),
            shape: v.shape.clone(),
            world_from_local: base * link_pose * v.origin,
            rgba: v.rgba,
        });
    }
    (frame, warnings)
}

/// The world position of the centre of a link's first visual at configuration `q` (for
/// checking where a link appears in an image).
pub fn visual_centre(scene: &Scene, robot: &Robot, q: &[f64], link: &str) -> Option<[f64; 3]> {
    let li = robot.link(link)?;
    let origin = robot.links[li].visuals.first()?.origin;
    let b = &scene.robot.base;
    let pose = pose_from_xyz_rpy(b.xyz, b.rpy) * robot.forward(q).get(li)? * origin;
    let p: Vector3<f64> = pose.translation.vector;
    Some([p.x, p.y, p.z])
}
