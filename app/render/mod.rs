//! The renderer: draws the kitchen (table, regions, objects, particles and the robot at a
//! `WorldState`) with wgpu, headless into images and videos, or into a caller's render pass.
//!
//! The pieces follow the data flow: [`scene_frame::frame_for`] turns a scene, a robot and a
//! world state into a [`FrameDesc`] (plain geometry, colours and a camera); a [`Renderer`]
//! draws a `FrameDesc`; [`video::VideoWriter`] encodes the images into an MP4.
//!
//! Lighting is Blinn-Phong with an ambient term and one directional light that casts shadows
//! through a shadow map sampled with 3x3 PCF; colours are given in sRGB and written to an sRGB
//! target, so shading happens in linear space.

pub mod camera;
pub mod frame;
mod gpu;
pub mod heap;
pub mod mesh;
pub mod scene_frame;
pub mod video;

pub use camera::{Camera, CameraPreset};
pub use frame::{DrawItem, FrameDesc, ItemShape, ParticleInstance};
pub use gpu::{DEPTH_FORMAT, Renderer};
pub use scene_frame::{RobotVisuals, frame_for, home_configuration, initial_state, visual_centre};
pub use video::{VideoError, VideoWriter};

/// The largest width or height of a frame, in pixels.
pub const MAX_FRAME_SIZE: u32 = 8192;

/// Why a frame could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No wgpu adapter at all, not even a software one.
    #[error(
        "no GPU adapter found; on Debian/Ubuntu install mesa-vulkan-drivers libvulkan1 \
         (software Vulkan, lavapipe) or a GPU driver, then try again"
    )]
    NoAdapter,
    /// The adapter refused to give a device.
    #[error("the GPU adapter '{adapter}' gave no device: {message}")]
    NoDevice { adapter: String, message: String },
    /// A width or height outside 1..=MAX_FRAME_SIZE.
    #[error(
        "invalid frame size {width}x{height}: width and height must be between 1 and {MAX_FRAME_SIZE}"
    )]
    InvalidSize { width: u32, height: u32 },
    /// A pose, size or colour of a frame item that is not a finite number.
    #[error("frame item '{item}': {message}")]
    InvalidItem { item: String, message: String },
    /// A camera that cannot be used.
    #[error("{0}")]
    Camera(String),
    /// The scene does not fit the robot (a home joint it lacks).
    #[error(transparent)]
    Scene(#[from] crate::motion::planner::PlanError),
    /// The GPU reported an error (validation, out of memory, a lost device).
    #[error("GPU error while {during}: {message}")]
    Gpu { during: String, message: String },
    /// The rendered image could not be read back.
    #[error("could not read the rendered image back: {0}")]
    Readback(String),
}
