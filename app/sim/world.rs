//! Building the rapier world of a scene: table, floor, objects (containers hollow and open on
//! top), particles inside the objects that hold something, and the arm as kinematic bodies.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

use super::convert;
use crate::motion::robot::{Robot, Shape, load_mesh};
use crate::scene::{ObjectShape, Scene, SceneObject};

/// Particle radius (metres).
pub const PARTICLE_RADIUS_M: f64 = 0.005;
/// Segments of a hollow cylinder's wall.
const CYLINDER_SEGMENTS: usize = 16;

pub(crate) const G_STATIC: Group = Group::GROUP_1;
pub(crate) const G_ARM: Group = Group::GROUP_2;
pub(crate) const G_OBJECT: Group = Group::GROUP_3;
pub(crate) const G_PARTICLE: Group = Group::GROUP_4;

/// Collision groups of an object's colliders; `touch_arm` false while the arm handles it (the
/// grasp itself is a joint, the finger geometry is approximate).
pub(crate) fn object_groups(touch_arm: bool) -> InteractionGroups {
    let mut filter = G_STATIC | G_OBJECT | G_PARTICLE;
    if touch_arm {
        filter |= G_ARM;
    }
    InteractionGroups::new(G_OBJECT, filter, InteractionTestMode::And)
}

/// An object in the world.
pub(crate) struct ObjectBody {
    pub handle: RigidBodyHandle,
    pub colliders: Vec<ColliderHandle>,
}

/// Particles that start in one object.
pub(crate) struct ParticleBodies {
    pub source: usize,
    pub class: String,
    pub bodies: Vec<RigidBodyHandle>,
}

/// The world and the handles sous needs to drive and read it.
pub(crate) struct World {
    pub physics: PhysicsWorld,
    /// The body of each robot link that has visuals (index = link index).
    pub links: Vec<Option<RigidBodyHandle>>,
    pub objects: Vec<ObjectBody>,
    pub particles: Vec<ParticleBodies>,
}

/// Is a noun class a liquid (poured with little friction)?
pub fn is_liquid(class: &str) -> bool {
    matches!(
        class,
        "milk"
            | "water"
            | "juice"
            | "coffee"
            | "tea"
            | "oil"
            | "sauce"
            | "wine"
            | "beer"
            | "liquid"
    )
}

/// Whether an object is simulated hollow and open on top.
pub fn is_hollow(o: &SceneObject) -> bool {
    o.container || o.contents.is_some()
}

/// Builds the world of a scene: the arm at `q0`, the particle counts of `options.particles`
/// (when given) in every object that holds something. Warnings (a missing mesh, ...) are
/// pushed to `warnings`.
pub(crate) fn build(
    scene: &Scene,
    robot: &Robot,
    base: &Isometry3<f64>,
    q0: &[f64],
    options: &super::SimOptions,
    warnings: &mut Vec<String>,
) -> Result<World, String> {
    let (hz, seed, particles) = (options.hz, options.seed, options.particles);
    let mut physics = PhysicsWorld::new();
    physics.gravity = Vector::new(0.0, 0.0, -9.81);
    physics.integration_parameters.dt = (1.0 / hz) as Real;
    physics.integration_parameters.num_solver_iterations = 8;
    // Rapier's tolerances scale with the typical object size (default 1 m). Kitchen things
    // are about 10 cm and particles 1 cm: at 1 m every particle would keep contact pairs
    // with everything within 2 cm.
    physics.integration_parameters.length_unit = 0.1;

    // The table, and a floor that catches whatever falls off it.
    let t = &scene.table;
    let static_groups =
        InteractionGroups::new(G_STATIC, G_OBJECT | G_PARTICLE, InteractionTestMode::And);
    let table_pose = Isometry3::translation(t.center[0], t.center[1], t.center[2]);
    let table_top = scene.table_top();
    let floor_z = table_top - 0.75;
    let fixed = physics.insert_body(RigidBodyBuilder::fixed());
    for (pose, half) in [
        (
            table_pose,
            [0.5 * t.size[0], 0.5 * t.size[1], 0.5 * t.size[2]],
        ),
        (
            Isometry3::translation(t.center[0], t.center[1], floor_z - 0.05),
            [3.0, 3.0, 0.05],
        ),
    ] {
        physics.insert_collider(
            ColliderBuilder::cuboid(half[0] as Real, half[1] as Real, half[2] as Real)
                .position(convert::pose(&pose))
                .friction(0.7)
                .collision_groups(static_groups),
            Some(fixed),
        );
    }

    let mut objects = Vec::with_capacity(scene.objects.len());
    for o in &scene.objects {
        let pose = o.pose.isometry();
        let handle = physics.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(convert::pose(&pose))
                .angular_damping(0.5),
        );
        let parts = object_parts(o);
        let mass = (o.mass_kg / parts.len() as f64) as Real;
        let colliders = parts
            .into_iter()
            .map(|collider| {
                physics.insert_collider(
                    collider
                        .mass(mass)
                        .friction(0.7)
                        .collision_groups(object_groups(true)),
                    Some(handle),
                )
            })
            .collect();
        objects.push(ObjectBody { handle, colliders });
    }

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut groups = Vec::new();
    for (index, o) in scene.objects.iter().enumerate() {
        let Some(contents) = &o.contents else {
            continue;
        };
        let count = particles.unwrap_or(contents.particles);
        let positions = fill_positions(o, count, &mut rng).ok_or_else(|| {
            format!(
                "the {} cannot hold {count} particles of {} (radius {} mm): give fewer",
                o.name(),
                contents.class,
                PARTICLE_RADIUS_M * 1000.0
            )
        })?;
        let liquid = is_liquid(&contents.class);
        let density = if liquid { 1000.0 } else { 500.0 };
        let mut bodies = Vec::with_capacity(positions.len());
        for p in positions {
            let h = physics.insert_body(
                RigidBodyBuilder::dynamic()
                    .translation(convert::point(&p))
                    // Drag: a stream leaves at pouring speed, not at the speed of a sphere
                    // sliding down a frictionless chute the length of the container.
                    .linear_damping(if liquid { 8.0 } else { 6.0 })
                    .angular_damping(2.0)
                    .soft_ccd_prediction((1.5 * PARTICLE_RADIUS_M) as Real),
            );
            physics.insert_collider(
                ColliderBuilder::ball(PARTICLE_RADIUS_M as Real)
                    .density(density)
                    .friction(if liquid { 0.02 } else { 0.5 })
                    .restitution(0.0)
                    .collision_groups(InteractionGroups::new(
                        G_PARTICLE,
                        G_STATIC | G_OBJECT | G_PARTICLE,
                        InteractionTestMode::And,
                    )),
                Some(h),
            );
            bodies.push(h);
        }
        groups.push(ParticleBodies {
            source: index,
            class: contents.class.clone(),
            bodies,
        });
    }

    // The arm: one kinematic body per link with visuals, colliders from the visuals. It
    // pushes objects but not particles: its fingers reach inside what it holds.
    let arm_groups = InteractionGroups::new(G_ARM, G_OBJECT, InteractionTestMode::And);
    let poses = robot.forward(q0);
    let mut links = vec![None; robot.links.len()];
    let mut missing_mesh_warned = false;
    for (i, link) in robot.links.iter().enumerate() {
        if link.visuals.is_empty() {
            continue;
        }
        let handle = physics.insert_body(
            RigidBodyBuilder::kinematic_position_based().pose(convert::pose(&(base * poses[i]))),
        );
        for visual in &link.visuals {
            let turn_z_to_y = Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            );
            let (collider, extra) = match &visual.shape {
                Shape::Box { size } => (
                    ColliderBuilder::cuboid(
                        (0.5 * size[0]) as Real,
                        (0.5 * size[1]) as Real,
                        (0.5 * size[2]) as Real,
                    ),
                    Isometry3::identity(),
                ),
                Shape::Cylinder { radius, length } => (
                    ColliderBuilder::cylinder((0.5 * length) as Real, *radius as Real),
                    turn_z_to_y,
                ),
                Shape::Capsule { radius, length } => (
                    ColliderBuilder::capsule_z((0.5 * length) as Real, *radius as Real),
                    Isometry3::identity(),
                ),
                Shape::Sphere { radius } => (
                    ColliderBuilder::ball(*radius as Real),
                    Isometry3::identity(),
                ),
                Shape::Mesh {
                    filename,
                    path,
                    scale,
                } => {
                    let hull = path
                        .as_ref()
                        .and_then(|p| load_mesh(p, *scale).ok())
                        .and_then(|m| {
                            let points: Vec<Vector> = m
                                .vertices
                                .iter()
                                .map(|v| Vector::new(v[0], v[1], v[2]))
                                .collect();
                            ColliderBuilder::convex_hull(&points)
                        });
                    if hull.is_none() && !missing_mesh_warned {
                        warnings.push(format!(
                            "link '{}': mesh '{filename}' could not be read; the simulator uses a 5 cm box in its place",
                            link.name
                        ));
                        missing_mesh_warned = true;
                    }
                    (
                        hull.unwrap_or_else(|| ColliderBuilder::cuboid(0.025, 0.025, 0.025)),
                        Isometry3::identity(),
                    )
                }
            };
            physics.insert_collider(
                collider
                    .position(convert::pose(&(visual.origin * extra)))
                    .collision_groups(arm_groups)
                    .density(0.0),
                Some(handle),
            );
        }
        links[i] = Some(handle);
    }
    Ok(World {
        physics,
        links,
        objects,
        particles: groups,
    })
}

/// A cylinder along z (rapier's cylinders stand along y).
fn z_cylinder(half_height: f64, radius: f64) -> ColliderBuilder {
    ColliderBuilder::cylinder(half_height as Real, radius as Real).position(convert::pose(
        &Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        ),
    ))
}

fn cuboid_at(center: Vector3<f64>, yaw: f64, half: [f64; 3]) -> ColliderBuilder {
    ColliderBuilder::cuboid(half[0] as Real, half[1] as Real, half[2] as Real).position(
        convert::pose(&Isometry3::from_parts(
            Translation3::from(center),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )),
    )
}

/// The colliders of an object in its own frame: a solid, or a bottom and walls when it is
/// hollow (containers, and objects that hold something to pour).
fn object_parts(o: &SceneObject) -> Vec<ColliderBuilder> {
    let [sx, sy, sz] = o.size;
    if !is_hollow(o) {
        return vec![match o.shape {
            ObjectShape::Box => {
                ColliderBuilder::cuboid((0.5 * sx) as Real, (0.5 * sy) as Real, (0.5 * sz) as Real)
            }
            ObjectShape::Cylinder => z_cylinder(0.5 * sz, 0.5 * sx),
            ObjectShape::Sphere => ColliderBuilder::ball((0.5 * sx) as Real),
        }];
    }
    let w = wall(o);
    let bottom_z = -0.5 * sz + 0.5 * w;
    match o.shape {
        ObjectShape::Box | ObjectShape::Sphere => vec![
            cuboid_at(
                Vector3::new(0.0, 0.0, bottom_z),
                0.0,
                [0.5 * sx, 0.5 * sy, 0.5 * w],
            ),
            cuboid_at(
                Vector3::new(0.5 * (sx - w), 0.0, 0.0),
                0.0,
                [0.5 * w, 0.5 * sy, 0.5 * sz],
            ),
            cuboid_at(
                Vector3::new(-0.5 * (sx - w), 0.0, 0.0),
                0.0,
                [0.5 * w, 0.5 * sy, 0.5 * sz],
            ),
            cuboid_at(
                Vector3::new(0.0, 0.5 * (sy - w), 0.0),
                0.0,
                [0.5 * sx - w, 0.5 * w, 0.5 * sz],
            ),
            cuboid_at(
                Vector3::new(0.0, -0.5 * (sy - w), 0.0),
                0.0,
                [0.5 * sx - w, 0.5 * w, 0.5 * sz],
            ),
        ],
        ObjectShape::Cylinder => {
            let r = 0.5 * sx;
            let mut parts =
                vec![z_cylinder(0.5 * w, r).translation(Vector::new(0.0, 0.0, bottom_z as Real))];
            let n = CYLINDER_SEGMENTS as f64;
            // Segments overlap a little so the wall has no gaps at its corners.
            let half_chord = r * (std::f64::consts::PI / n).tan() * 1.05;
            for k in 0..CYLINDER_SEGMENTS {
                let a = 2.0 * std::f64::consts::PI * k as f64 / n;
                let c = Vector3::new(a.cos(), a.sin(), 0.0) * (r - 0.5 * w);
                parts.push(cuboid_at(c, a, [0.5 * w, half_chord, 0.5 * sz]));
            }
            parts
        }
    }
}

/// The wall thickness of a hollow object (see [`SceneObject::wall_m`]).
pub fn wall(o: &SceneObject) -> f64 {
    o.wall_m()
}

/// The inside of a hollow object, in its frame: (half extents along x and y, or the radius
/// twice for a cylinder; the z of the inner bottom; the z of the rim).
pub fn interior(o: &SceneObject) -> (f64, f64, f64, f64) {
    let w = wall(o);
    let [sx, sy, sz] = o.size;
    (0.5 * sx - w, 0.5 * sy - w, -0.5 * sz + w, 0.5 * sz)
}

/// Whether a point (object frame) lies inside the hollow of an object, up to `above` over
/// the rim.
pub fn inside(o: &SceneObject, p: &Point3<f64>, above: f64) -> bool {
    let (hx, hy, bottom, rim) = interior(o);
    let in_plane = match o.shape {
        ObjectShape::Cylinder => p.x.hypot(p.y) <= hx,
        _ => p.x.abs() <= hx && p.y.abs() <= hy,
    };
    in_plane && p.z >= bottom && p.z <= rim + above
}

/// Start positions (world) of `count` particles, stacked in layers from the inner bottom of
/// the object with a small seeded jitter; `None` when they do not fit below 90 % of its
/// height.
pub(crate) fn fill_positions(
    o: &SceneObject,
    count: u32,
    rng: &mut ChaCha8Rng,
) -> Option<Vec<Point3<f64>>> {
    let r = PARTICLE_RADIUS_M;
    let (hx, hy, bottom, rim) = interior(o);
    let spacing = 2.0 * r * 1.08;
    let (hx, hy) = (hx - r * 1.1, hy - r * 1.1);
    if hx < 0.0 || hy < 0.0 {
        return None;
    }
    if count as usize > crate::limits::PARTICLES {
        return None;
    }
    let nx = (2.0 * hx / spacing).floor() as i64;
    let ny = (2.0 * hy / spacing).floor() as i64;
    // A container kilometres wide is not walked cell by cell.
    const MAX_GRID: i64 = 10_000_000;
    if nx.saturating_add(1).saturating_mul(ny.saturating_add(1)) > MAX_GRID {
        return None;
    }
    // One layer of places; no more of them than particles (the first layer is filled in
    // this order, so the places past `count` would never be used).
    let mut layer = Vec::new();
    'grid: for i in 0..=nx {
        for j in 0..=ny {
            if layer.len() == count as usize {
                break 'grid;
            }
            let x = -hx + i as f64 * spacing;
            let y = -hy + j as f64 * spacing;
            let fits = match o.shape {
                ObjectShape::Cylinder => x.hypot(y) <= hx,
                _ => true,
            };
            if fits {
                layer.push((x, y));
            }
        }
    }
    if layer.is_empty() {
        return None;
    }
    let pose = o.pose.isometry();
    let top = bottom + 0.9 * (rim - bottom);
    let mut z = bottom + r * 1.05;
    // What the container holds, layer by layer as filled below, is counted before anything
    // is reserved: a count past it is refused without allocating for it.
    let layers = if top >= z {
        (((top - z) / spacing).floor() as usize).saturating_add(1)
    } else {
        0
    };
    if (count as usize) > layers.saturating_mul(layer.len()) {
        return None;
    }
    let mut out = Vec::with_capacity(count as usize);
    'fill: loop {
        if out.len() == count as usize {
            break;
        }
        if z > top {
            return None;
        }
        for &(x, y) in &layer {
            if out.len() == count as usize {
                break 'fill;
            }
            let jitter = 0.04 * r;
            let p = Point3::new(
                x + rng.random_range(-jitter..jitter),
                y + rng.random_range(-jitter..jitter),
                z,
            );
            out.push(pose * p);
        }
        z += spacing;
    }
    Some(out)
}
