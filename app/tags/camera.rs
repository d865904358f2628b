//! A pinhole camera (`sous.camera/1`): the image size and intrinsics a photo was taken
//! with, and where the camera was when sous rendered it (for checking what is located).
//!
//! ```json
//! { "format": "sous.camera/1", "width": 1280, "height": 720,
//!   "fx": 869.1, "fy": 869.1, "cx": 640.0, "cy": 360.0 }
//! ```
//! `fx`, `fy` are the focal lengths in pixels, `cx`, `cy` the principal point in pixels from
//! the image's top-left corner. The lens is taken as distortion-free: undistort a photo
//! first (OpenCV's `undistort`) if its lens is not.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::TagError;
use crate::scene::Pose;

/// The `format` of camera files.
pub const CAMERA_FORMAT: &str = "sous.camera/1";

/// A camera's intrinsics for images of `width` x `height` pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraModel {
    pub format: String,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Where the camera was (its frame: +z forward, +x right, +y down in the image) in the
    /// world, when known: sous writes it for the images it renders.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world_from_camera: Option<Pose>,
}

impl CameraModel {
    /// A camera with these intrinsics and no known pose.
    pub fn new(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self {
            format: CAMERA_FORMAT.into(),
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            world_from_camera: None,
        }
    }

    /// Reads and checks a camera file.
    pub fn load(path: &Path) -> Result<Self, TagError> {
        let text = crate::fsutil::read_text(path, crate::limits::CONFIG)?;
        let bad = |message: String| TagError::Camera {
            path: path.to_path_buf(),
            message,
        };
        let camera: Self = crate::fsutil::parse_json(&text).map_err(|e| {
            bad(if e.json_path.is_empty() {
                e.message
            } else {
                format!("{}: {}", e.json_path, e.message)
            })
        })?;
        camera.check().map_err(bad)?;
        Ok(camera)
    }

    /// Checks the numbers: finite, focal lengths that give a field of view between 1 and 170
    /// degrees, the principal point inside the image.
    pub fn check(&self) -> Result<(), String> {
        if self.format != CAMERA_FORMAT {
            return Err(format!(
                "format: unsupported camera format '{}' (this version of sous reads '{CAMERA_FORMAT}')",
                self.format
            ));
        }
        let max = crate::limits::IMAGE_PIXELS;
        if self.width == 0 || self.height == 0 || self.width > max || self.height > max {
            return Err(format!(
                "the image size {}x{} must be 1 to {max} pixels a side",
                self.width, self.height
            ));
        }
        for (name, f, side) in [("fx", self.fx, self.width), ("fy", self.fy, self.height)] {
            // A field of view of 170 degrees has f = side / (2 tan 85deg), 1 degree f = 57 side.
            let (lo, hi) = (0.04 * side as f64, 60.0 * side as f64);
            if !f.is_finite() || f < lo || f > hi {
                return Err(format!(
                    "{name} = {f}: a focal length in pixels for a {side}-pixel side lies between \
                     {lo:.0} and {hi:.0} (a field of view from 170 to 1 degree)"
                ));
            }
        }
        for (name, c, side) in [("cx", self.cx, self.width), ("cy", self.cy, self.height)] {
            if !c.is_finite() || c < 0.0 || c > side as f64 {
                return Err(format!(
                    "{name} = {c}: the principal point lies inside the image (0 to {side} pixels)"
                ));
            }
        }
        if let Some(p) = &self.world_from_camera
            && !p.xyz.iter().chain(&p.rpy).all(|x| x.is_finite())
        {
            return Err("world_from_camera: every number must be finite".into());
        }
        if self.fx / self.fy > 4.0 || self.fy / self.fx > 4.0 {
            return Err(format!(
                "fx = {} and fy = {} are too far apart for a camera's pixels",
                self.fx, self.fy
            ));
        }
        Ok(())
    }

    /// Whether an image fits this camera.
    pub fn check_image(&self, width: u32, height: u32) -> Result<(), String> {
        if (width, height) != (self.width, self.height) {
            return Err(format!(
                "the image is {width}x{height} pixels but the camera's intrinsics are for \
                 {}x{} (scale fx, fy, cx, cy with the image)",
                self.width, self.height
            ));
        }
        Ok(())
    }

    /// Where a point in the camera's frame lands in the image (pixels); `None` behind it.
    pub fn project(&self, p: nalgebra::Point3<f64>) -> Option<[f64; 2]> {
        (p.z > 1e-9).then(|| [self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy])
    }

    /// Writes the camera file atomically.
    pub fn save(&self, path: &Path) -> Result<(), crate::fsutil::FileError> {
        crate::fsutil::write_json(path, self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absurd_cameras_are_refused_with_the_field() {
        let good = CameraModel::new(640, 480, 600.0, 600.0, 320.0, 240.0);
        assert!(good.check().is_ok());
        type Change = fn(&mut CameraModel);
        let cases: [(Change, &str); 6] = [
            (|c| c.fx = 0.0, "fx = 0"),
            (|c| c.fy = f64::NAN, "fy = NaN"),
            (|c| c.fx = 1e9, "fx = 1000000000"),
            (|c| c.cx = 700.0, "cx = 700"),
            (|c| c.width = 0, "image size 0x480"),
            (|c| c.fy = 2600.0, "too far apart"),
        ];
        for (change, expected) in cases {
            let mut c = good.clone();
            change(&mut c);
            let err = c.check().unwrap_err();
            assert!(err.contains(expected), "{err} should contain {expected}");
        }
        assert!(good.check_image(640, 480).is_ok());
        assert!(
            good.check_image(1280, 960)
                .unwrap_err()
                .contains("1280x960")
        );
    }
}
