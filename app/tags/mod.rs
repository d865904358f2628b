//! AprilTags: the families' bitmaps (what the renderer draws and `sous tags draw` prints),
//! detection and pose estimation in a photo through AprilTag 3's C library (the `apriltag`
//! crate, built from the source it ships), the pinhole camera a photo was taken with, and
//! locating a scene's tagged objects from a photo of the workbench (`locate`).
//!
//! Frames: a camera looks down its +z with +x right and +y down in the image (OpenCV's and
//! AprilTag's convention); a tag's frame has +z out of its printed face, +x to its right and
//! +y up as it is read (`scene::Tag`).

pub mod camera;
pub mod detect;
pub mod family;
pub mod locate;
mod solve;

pub use camera::CameraModel;
pub use detect::{Detection, Detector, GrayImage, load_gray, load_image};
pub use family::TagBitmap;
pub use locate::{Located, LocatedObject, locate};

use std::path::PathBuf;

/// Why a photo, a camera file or a located scene could not be used.
#[derive(Debug, thiserror::Error)]
pub enum TagError {
    #[error(transparent)]
    File(#[from] crate::fsutil::FileError),
    /// A file that is not an image sous reads (PNG, JPEG).
    #[error("{}: not an image sous can read (PNG or JPEG): {message}", path.display())]
    Image { path: PathBuf, message: String },
    /// A camera file that cannot be used.
    #[error("{}: {message}", path.display())]
    Camera { path: PathBuf, message: String },
    /// A photo that does not fit its camera, or a detector that could not be made.
    #[error("{}: {message}", path.display())]
    Detect { path: PathBuf, message: String },
    /// What the photo shows cannot place the scene's objects.
    #[error("{}: {message}", path.display())]
    Locate { path: PathBuf, message: String },
}
