//! The orbit camera (z up) and the presets derived from a scene.

use std::str::FromStr;

use nalgebra::{Matrix4, Point3, Vector3, Vector4};

use super::RenderError;
use crate::scene::Scene;

/// The near and far clip distances (metres): the kitchen is a few metres across, and a near
/// plane of 5 cm keeps depth precise enough for the floor grid.
const NEAR: f64 = 0.05;
const FAR: f64 = 60.0;

/// A camera orbiting a target point: `yaw_deg` turns about world z from +x, `pitch_deg` lifts
/// the eye above the horizontal plane through the target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    /// Distance from the eye to the target (metres).
    pub distance_m: f64,
    /// The point looked at (world frame, metres).
    pub target: [f64; 3],
    /// Vertical field of view (degrees).
    pub fov_y_deg: f64,
}

/// The named views of a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraPreset {
    /// From beyond the table's far edge (+x), looking back at the robot.
    Front,
    /// From the robot's right (-y).
    Side,
    /// From above, almost straight down.
    Top,
    /// An egocentric view from behind and above the robot base, like a demonstrator's head
    /// camera looking down at the workbench.
    Head,
    /// The robot's camera over the workbench: above the table's far edge, looking down at
    /// it, with a known lens (`Camera::model` gives its intrinsics); what `sous scene
    /// locate` reads tags from.
    Workbench,
}

const PRESET_NAMES: &str = "front, side, top, head, workbench";

/// The vertical field of view of the workbench camera (degrees).
pub const WORKBENCH_FOV_Y_DEG: f64 = 60.0;

impl FromStr for CameraPreset {
    type Err = RenderError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "front" => Ok(Self::Front),
            "side" => Ok(Self::Side),
            "top" => Ok(Self::Top),
            "head" => Ok(Self::Head),
            "workbench" => Ok(Self::Workbench),
            _ => Err(RenderError::Camera(format!(
                "unknown camera preset '{s}' (presets: {PRESET_NAMES})"
            ))),
        }
    }
}

impl CameraPreset {
    /// Every preset, in a fixed order.
    pub const ALL: [CameraPreset; 5] = [
        Self::Front,
        Self::Side,
        Self::Top,
        Self::Head,
        Self::Workbench,
    ];

    /// The preset's name, as `FromStr` reads it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Front => "front",
            Self::Side => "side",
            Self::Top => "top",
            Self::Head => "head",
            Self::Workbench => "workbench",
        }
    }

    /// The preset's camera for a scene.
    pub fn camera(self, scene: &Scene) -> Camera {
        let target = default_target(scene);
        let orbit = |yaw_deg, pitch_deg, distance_m| Camera {
            yaw_deg,
            pitch_deg,
            distance_m,
            target,
            fov_y_deg: 45.0,
        };
        match self {
            Self::Front => orbit(0.0, 25.0, 2.1),
            Self::Side => orbit(-90.0, 22.0, 2.2),
            Self::Top => orbit(0.0, 89.0, 2.0),
            Self::Head => {
                // A head camera: behind the robot base and above it, looking at the middle of
                // the table. Straight behind the base the arm's elbow (which points backwards
                // in the usual ready pose) fills the view, so the eye sits over the base's
                // left shoulder, as a demonstrator standing beside the robot would look.
                let base = scene.robot.base.xyz;
                let top = scene.table_top();
                let eye = [base[0] - 0.3, base[1] + 0.3, top + 1.0];
                let table = scene.table.center;
                // A wider lens than the orbit views, as head cameras have.
                Camera::look_at(eye, [table[0], table[1], top], 60.0)
            }
            Self::Workbench => {
                // Mounted 1.1 m over the table, a little towards its far side (away from
                // the robot), looking down at its middle: tall boxes hide little of what
                // stands behind them.
                let t = &scene.table;
                let top = scene.table_top();
                let eye = [t.center[0] + 0.15, t.center[1], top + 1.1];
                let target = [t.center[0] - 0.05, t.center[1], top];
                Camera::look_at(eye, target, WORKBENCH_FOV_Y_DEG)
            }
        }
    }
}

/// The centre of the table-top area that holds the objects: the middle of their footprint,
/// clamped into the table, 15 cm above its top (so that views frame the arm above it too).
pub fn default_target(scene: &Scene) -> [f64; 3] {
    let t = &scene.table;
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for o in &scene.objects {
        for i in 0..2 {
            lo[i] = lo[i].min(o.pose.xyz[i] - 0.5 * o.size[i]);
            hi[i] = hi[i].max(o.pose.xyz[i] + 0.5 * o.size[i]);
        }
    }
    let mut xy = [t.center[0], t.center[1]];
    if lo[0].is_finite() {
        for i in 0..2 {
            let (a, b) = (t.center[i] - 0.5 * t.size[i], t.center[i] + 0.5 * t.size[i]);
            xy[i] = (0.5 * (lo[i] + hi[i])).clamp(a.min(b), b.max(a));
        }
    }
    [xy[0], xy[1], scene.table_top() + 0.15]
}

impl Camera {
    /// The orbit camera whose eye is at `eye`, looking at `target`.
    pub fn look_at(eye: [f64; 3], target: [f64; 3], fov_y_deg: f64) -> Self {
        let d = Vector3::from(eye) - Vector3::from(target);
        let distance_m = d.norm().max(1e-6);
        Self {
            yaw_deg: d.y.atan2(d.x).to_degrees(),
            pitch_deg: (d.z / distance_m).clamp(-1.0, 1.0).asin().to_degrees(),
            distance_m,
            target,
            fov_y_deg,
        }
    }

    /// A camera from a preset name (`front|side|top|head`) or `YAW,PITCH,DIST` (degrees,
    /// degrees, metres) orbiting the scene's default target.
    pub fn parse(text: &str, scene: &Scene) -> Result<Self, RenderError> {
        let bad = |why: &str| {
            RenderError::Camera(format!(
                "bad camera '{text}': {why} (give a preset: {PRESET_NAMES}; or YAW,PITCH,DIST \
                 in degrees, degrees, metres, like 30,25,2.2)"
            ))
        };
        let trimmed = text.trim();
        if !trimmed.contains(',') {
            return trimmed
                .parse::<CameraPreset>()
                .map(|p| p.camera(scene))
                .map_err(|_| bad("not a preset"));
        }
        let parts: Vec<&str> = trimmed.split(',').map(str::trim).collect();
        if parts.len() != 3 {
            return Err(bad("expected three numbers"));
        }
        let mut v = [0.0; 3];
        for (slot, part) in v.iter_mut().zip(&parts) {
            *slot = part
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(&format!("'{part}' is not a number")))?;
        }
        if !(-90.0..=90.0).contains(&v[1]) {
            return Err(bad("the pitch must be between -90 and 90 degrees"));
        }
        if v[2] <= 0.0 {
            return Err(bad("the distance must be positive"));
        }
        Ok(Self {
            yaw_deg: v[0],
            pitch_deg: v[1],
            distance_m: v[2],
            target: default_target(scene),
            fov_y_deg: 45.0,
        })
    }

    /// Checks that every number is finite and the distance and field of view are usable.
    pub fn validate(&self) -> Result<(), RenderError> {
        let finite = [
            self.yaw_deg,
            self.pitch_deg,
            self.distance_m,
            self.fov_y_deg,
        ]
        .iter()
        .chain(&self.target)
        .all(|x| x.is_finite());
        if !finite || self.distance_m <= 0.0 || !(1.0..=170.0).contains(&self.fov_y_deg) {
            return Err(RenderError::Camera(format!(
                "invalid camera {self:?}: numbers must be finite, the distance positive and \
                 the field of view between 1 and 170 degrees"
            )));
        }
        Ok(())
    }

    /// The eye position in the world.
    pub fn eye(&self) -> [f64; 3] {
        // Straight up or down has no defined "up" direction; stay a hair off the pole.
        let pitch = self.pitch_deg.clamp(-89.9, 89.9).to_radians();
        let yaw = self.yaw_deg.to_radians();
        let d = self.distance_m;
        [
            self.target[0] + d * pitch.cos() * yaw.cos(),
            self.target[1] + d * pitch.cos() * yaw.sin(),
            self.target[2] + d * pitch.sin(),
        ]
    }

    /// World to camera (right-handed, looking down -z, y up in the image).
    pub fn view(&self) -> Matrix4<f64> {
        Matrix4::look_at_rh(
            &Point3::from(self.eye()),
            &Point3::from(self.target),
            &Vector3::z(),
        )
    }

    /// World to clip space for wgpu (depth 0 at the near plane, 1 at the far plane).
    pub fn view_proj_f64(&self, aspect: f64) -> Matrix4<f64> {
        perspective_zo(self.fov_y_deg.to_radians(), aspect, NEAR, FAR) * self.view()
    }

    /// World to clip space for wgpu (depth range 0..1), for a viewport of `aspect` = w / h.
    pub fn view_proj(&self, aspect: f32) -> Matrix4<f32> {
        self.view_proj_f64(aspect as f64).cast::<f32>()
    }

    /// Where a world point lands in a `width` x `height` image, in pixels from the top-left
    /// corner; `None` behind the camera or outside the image.
    pub fn project(&self, world_point: [f64; 3], width: u32, height: u32) -> Option<[f32; 2]> {
        if width == 0 || height == 0 {
            return None;
        }
        let clip = self.view_proj_f64(width as f64 / height as f64)
            * Vector4::new(world_point[0], world_point[1], world_point[2], 1.0);
        if clip.w <= 1e-9 {
            return None;
        }
        let (x, y, z) = (clip.x / clip.w, clip.y / clip.w, clip.z / clip.w);
        if !(-1.0..=1.0).contains(&x) || !(-1.0..=1.0).contains(&y) || !(0.0..=1.0).contains(&z) {
            return None;
        }
        Some([
            ((x + 1.0) * 0.5 * width as f64) as f32,
            ((1.0 - y) * 0.5 * height as f64) as f32,
        ])
    }
}

impl Camera {
    /// The pinhole model of this camera for `width` x `height` images: the intrinsics the
    /// renderer's projection has (square pixels, the principal point in the middle) and the
    /// camera's pose (its frame: +z forward, +y down in the image).
    pub fn model(&self, width: u32, height: u32) -> crate::tags::CameraModel {
        let f = 0.5 * height as f64 / (0.5 * self.fov_y_deg.to_radians()).tan();
        let mut m = crate::tags::CameraModel::new(
            width,
            height,
            f,
            f,
            0.5 * width as f64,
            0.5 * height as f64,
        );
        m.world_from_camera = Some(crate::scene::Pose::from_isometry(&self.world_from_camera()));
        m
    }

    /// The camera's frame in the world, as a pinhole camera's: +z forward, +x right, +y down.
    pub fn world_from_camera(&self) -> nalgebra::Isometry3<f64> {
        // The view's own transform (`view`), its frame turned from y up, looking down -z.
        let gl_from_world = nalgebra::Isometry3::look_at_rh(
            &Point3::from(self.eye()),
            &Point3::from(self.target),
            &Vector3::z(),
        );
        let flip =
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        gl_from_world.inverse() * flip
    }
}

/// A right-handed perspective projection with wgpu's 0..1 depth range.
fn perspective_zo(fov_y: f64, aspect: f64, near: f64, far: f64) -> Matrix4<f64> {
    let f = 1.0 / (0.5 * fov_y).tan();
    let mut m = Matrix4::zeros();
    m[(0, 0)] = f / aspect;
    m[(1, 1)] = f;
    m[(2, 2)] = far / (near - far);
    m[(2, 3)] = near * far / (near - far);
    m[(3, 2)] = -1.0;
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_projects_to_the_image_centre() {
        let cam = Camera {
            yaw_deg: 30.0,
            pitch_deg: 20.0,
            distance_m: 2.0,
            target: [0.5, 0.1, 0.0],
            fov_y_deg: 45.0,
        };
        let p = cam.project(cam.target, 320, 240).unwrap();
        assert!(
            (p[0] - 160.0).abs() < 1e-3 && (p[1] - 120.0).abs() < 1e-3,
            "{p:?}"
        );
        // A point above the target is higher in the image (smaller row).
        let up = cam.project([0.5, 0.1, 0.2], 320, 240).unwrap();
        assert!(up[1] < 120.0);
        // A point behind the eye is not in the image.
        let e = cam.eye();
        let behind = [2.0 * e[0] - 0.5, 2.0 * e[1] - 0.1, 2.0 * e[2]];
        assert_eq!(cam.project(behind, 320, 240), None);
    }

    #[test]
    fn look_at_round_trips() {
        let cam = Camera::look_at([-0.35, 0.0, 0.75], [0.5, 0.0, 0.0], 60.0);
        let e = cam.eye();
        assert!((e[0] + 0.35).abs() < 1e-9 && e[1].abs() < 1e-9 && (e[2] - 0.75).abs() < 1e-9);
    }
}
