//! A scene's tagged objects moved to where a photo of the workbench shows them.
//!
//! The camera's pose comes from the tags fixed on the table (`Scene::tags`): every corner of
//! every table tag seen, fitted at once (least squares on the reprojection error, from the
//! pose of the best single tag). Each object whose tag is seen then gets the position on the
//! table and the heading that reproject its tag's corners best, keeping its height, roll and
//! pitch from the scene (objects stand on the table as the scene says). An object whose tag
//! is not seen keeps its place and is named: it is never guessed.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use super::TagError;
use super::camera::CameraModel;
use super::detect::{Detection, Detector, GrayImage, tag_corners};
use super::solve::least_squares;
use crate::scene::{Pose, Scene, TagFamily};

/// A reprojection error (root mean square, pixels) above which a fit is reported as doubtful.
pub const DOUBTFUL_PX: f64 = 2.0;

/// One object moved to where its tag was seen.
#[derive(Debug, Clone, PartialEq)]
pub struct LocatedObject {
    pub name: String,
    pub family: TagFamily,
    pub id: u32,
    pub before: Pose,
    pub after: Pose,
    /// How far the object moved on the table (metres).
    pub moved_m: f64,
    /// Root-mean-square distance between the tag's corners as seen and as the located pose
    /// puts them (pixels).
    pub reprojection_px: f64,
}

/// What a photo told about a scene.
#[derive(Debug, Clone)]
pub struct Located {
    /// The scene with the located objects moved.
    pub scene: Scene,
    /// The camera's pose in the world (+z forward, +y down in the image).
    pub world_from_camera: Isometry3<f64>,
    /// The reprojection error of the table tags' corners at that pose (pixels, RMS).
    pub camera_reprojection_px: f64,
    /// The table tags the camera's pose rests on.
    pub table_tags: Vec<(TagFamily, u32)>,
    pub objects: Vec<LocatedObject>,
    /// Objects with a tag that the photo does not show (they keep their place).
    pub not_seen: Vec<String>,
    /// Everything found in the photo, drawn over it by the studio.
    pub detections: Vec<Detection>,
    /// Tags the scene does not know, doubtful fits: one line each, naming the tag.
    pub warnings: Vec<String>,
}

/// The pose of a 6-vector: a translation and a rotation vector applied after `base`.
fn perturbed(base: &Isometry3<f64>, p: &[f64]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        base.rotation * UnitQuaternion::from_scaled_axis(Vector3::new(p[3], p[4], p[5])),
    )
}

fn reprojection(
    camera: &CameraModel,
    camera_from_world: &Isometry3<f64>,
    world: &[Point3<f64>],
    seen: &[[f64; 2]],
    out: &mut Vec<f64>,
) {
    for (x, s) in world.iter().zip(seen) {
        match camera.project(camera_from_world * x) {
            Some(p) => out.extend([p[0] - s[0], p[1] - s[1]]),
            // Behind the camera: a large error, so the fit moves away from it.
            None => out.extend([1e6, 1e6]),
        }
    }
}

/// Locates the scene's tagged objects in `image`, taken with `camera`. `scene_path` and
/// `image_path` name the files in errors.
pub fn locate(
    scene: &Scene,
    scene_path: &Path,
    image: &GrayImage,
    image_path: &Path,
    camera: &CameraModel,
) -> Result<Located, TagError> {
    let at_image = |message: String| TagError::Locate {
        path: image_path.to_path_buf(),
        message,
    };
    let tags = scene.all_tags();
    if scene.tags.is_empty() {
        return Err(TagError::Locate {
            path: scene_path.to_path_buf(),
            message: "the scene has no tags fixed on the table (\"tags\"), so a camera's pose \
                      cannot be worked out from a photo"
                .into(),
        });
    }
    camera
        .check_image(image.width(), image.height())
        .map_err(|m| TagError::Detect {
            path: image_path.to_path_buf(),
            message: m,
        })?;
    let families: Vec<TagFamily> = tags.iter().map(|(_, t)| t.family).collect();
    let mut detector = Detector::new(&families).map_err(|m| TagError::Detect {
        path: image_path.to_path_buf(),
        message: m,
    })?;
    let size_of = |f: TagFamily, id: u32| {
        tags.iter()
            .find(|(_, t)| t.family == f && t.id == id)
            .map(|(_, t)| t.size)
    };
    let detections = detector
        .detect(image, Some(camera), &size_of)
        .map_err(|m| TagError::Detect {
            path: image_path.to_path_buf(),
            message: m,
        })?;

    let mut warnings = Vec::new();
    let mut by_tag: BTreeMap<(TagFamily, u32), Vec<&Detection>> = BTreeMap::new();
    for d in &detections {
        by_tag.entry((d.family, d.id)).or_default().push(d);
    }
    for ((family, id), seen) in &by_tag {
        match scene.tag_owner(*family, *id) {
            None => warnings.push(format!(
                "{}: tag {family} {id} is not in the scene; left alone",
                image_path.display()
            )),
            Some(owner) if seen.len() > 1 => {
                let what = owner.map_or("the table".to_string(), |i| {
                    format!("object '{}'", scene.objects[i].name())
                });
                return Err(at_image(format!(
                    "tag {family} {id} ({what}) is seen {} times, at pixels {}: which one is \
                     {what}'s cannot be told (every tag must be unique)",
                    seen.len(),
                    seen.iter()
                        .map(|d| format!("({:.0}, {:.0})", d.center[0], d.center[1]))
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            }
            Some(_) => {}
        }
    }
    let seen = |f: TagFamily, id: u32| by_tag.get(&(f, id)).and_then(|v| v.first().copied());

    // The camera from the table's tags.
    let mut world_pts = Vec::new();
    let mut image_pts = Vec::new();
    let mut table_tags = Vec::new();
    let mut init: Option<(f64, Isometry3<f64>)> = None;
    for t in &scene.tags {
        let Some(d) = seen(t.family, t.id) else {
            continue;
        };
        let world_from_tag = t
            .pose
            .as_ref()
            .expect("table tags have a pose (checked)")
            .isometry();
        for (c, s) in tag_corners(t.size).iter().zip(&d.corners) {
            world_pts.push(world_from_tag * Point3::from(*c));
            image_pts.push(*s);
        }
        table_tags.push((t.family, t.id));
        if let Some(p) = &d.pose {
            let guess = world_from_tag * p.camera_from_tag.inverse();
            if init.as_ref().is_none_or(|(e, _)| p.error < *e) {
                init = Some((p.error, guess));
            }
        }
    }
    let Some((_, init)) = init else {
        let names: Vec<String> = scene
            .tags
            .iter()
            .map(|t| format!("{} {}", t.family, t.id))
            .collect();
        return Err(at_image(format!(
            "none of the table's tags ({}) is seen, so where the camera was cannot be worked \
             out{}",
            names.join(", "),
            if detections.is_empty() {
                ": no tag at all is seen in the photo".to_string()
            } else {
                String::new()
            }
        )));
    };
    let t0 = init.translation.vector;
    let mut p = [t0.x, t0.y, t0.z, 0.0, 0.0, 0.0];
    let camera_rms = least_squares(&mut p, &|p| {
        let mut r = Vec::with_capacity(2 * world_pts.len());
        reprojection(
            camera,
            &perturbed(&init, p).inverse(),
            &world_pts,
            &image_pts,
            &mut r,
        );
        r
    });
    let world_from_camera = perturbed(&init, &p);
    if camera_rms > DOUBTFUL_PX {
        warnings.push(format!(
            "{}: the table's tags fit the camera's pose only to {camera_rms:.1} px; are they \
             where the scene says, and are the intrinsics right?",
            image_path.display()
        ));
    }
    let camera_from_world = world_from_camera.inverse();

    // The objects.
    let mut located = scene.clone();
    let mut objects = Vec::new();
    let mut not_seen = Vec::new();
    for (i, o) in scene.objects.iter().enumerate() {
        let Some(tag) = o.tag else { continue };
        let Some(d) = seen(tag.family, tag.id) else {
            not_seen.push(o.name().to_string());
            continue;
        };
        let mount = tag.on_object(o);
        let corners: Vec<Point3<f64>> = tag_corners(tag.size)
            .iter()
            .map(|c| mount * Point3::from(*c))
            .collect();
        // Its height, roll and pitch stay; its place and heading are fitted.
        let [roll, pitch, _] = o.pose.rpy;
        let z = o.pose.xyz[2];
        let object_at = |q: &[f64]| Pose {
            xyz: [q[0], q[1], z],
            rpy: [roll, pitch, wrap(q[2])],
        };
        // The start: the tag's own pose, else the scene's place.
        let guess = d
            .pose
            .map(|tp| world_from_camera * tp.camera_from_tag * mount.inverse())
            .unwrap_or_else(|| o.pose.isometry());
        let g = guess.translation.vector;
        let heading = guess.rotation * Vector3::x();
        let mut q = [g.x, g.y, heading.y.atan2(heading.x)];
        let rms = least_squares(&mut q, &|q| {
            let obj = object_at(q).isometry();
            let world: Vec<Point3<f64>> = corners.iter().map(|c| obj * c).collect();
            let mut r = Vec::with_capacity(8);
            reprojection(camera, &camera_from_world, &world, &d.corners, &mut r);
            r
        });
        let after = object_at(&q);
        if rms > DOUBTFUL_PX {
            warnings.push(format!(
                "{}: tag {} {} of '{}' fits only to {rms:.1} px: does the object stand on the \
                 table as the scene says?",
                image_path.display(),
                tag.family,
                tag.id,
                o.name()
            ));
        }
        let t = &scene.table;
        let on_table = (0..2).all(|k| (after.xyz[k] - t.center[k]).abs() <= 0.5 * t.size[k] + 0.05);
        if !on_table {
            warnings.push(format!(
                "{}: '{}' is located off the table, at ({:.3}, {:.3})",
                image_path.display(),
                o.name(),
                after.xyz[0],
                after.xyz[1]
            ));
        }
        let moved_m = ((after.xyz[0] - o.pose.xyz[0]).powi(2)
            + (after.xyz[1] - o.pose.xyz[1]).powi(2))
        .sqrt();
        located.objects[i].pose = after;
        objects.push(LocatedObject {
            name: o.name().to_string(),
            family: tag.family,
            id: tag.id,
            before: o.pose,
            after,
            moved_m,
            reprojection_px: rms,
        });
    }
    Ok(Located {
        scene: located,
        world_from_camera,
        camera_reprojection_px: camera_rms,
        table_tags,
        objects,
        not_seen,
        detections,
        warnings,
    })
}

/// An angle in (-pi, pi].
fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}
