//! What one frame shows: plain geometry with colours and a camera, independent of scenes.

use std::sync::Arc;

use nalgebra::Isometry3;

use super::RenderError;
use super::camera::Camera;
use crate::motion::robot::TriangleMesh;

/// The geometry of a frame item, in the item's local frame (metres).
#[derive(Debug, Clone, PartialEq)]
pub enum ItemShape {
    /// A box centred on the origin with full sizes along x, y, z.
    Box {
        size: [f64; 3],
    },
    /// A cylinder along z, centred on the origin.
    Cylinder {
        radius: f64,
        length: f64,
    },
    /// A cylinder along z with hemispherical caps; `length` is that of the cylinder part.
    Capsule {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    /// A box open on top (+z) with walls and a floor `wall` thick, centred like `Box`.
    OpenBox {
        size: [f64; 3],
        wall: f64,
    },
    /// A cylinder open on top (+z) with walls and a floor `wall` thick, centred like `Cylinder`.
    OpenCylinder {
        radius: f64,
        length: f64,
        wall: f64,
    },
    /// A triangle mesh; shared so that the renderer uploads it once (keyed by the pointer).
    Mesh(Arc<TriangleMesh>),
}

impl ItemShape {
    /// The numbers that size the shape (empty for meshes).
    fn params(&self) -> Vec<f64> {
        match self {
            Self::Box { size } => size.to_vec(),
            Self::Cylinder { radius, length } | Self::Capsule { radius, length } => {
                vec![*radius, *length]
            }
            Self::Sphere { radius } => vec![*radius],
            Self::OpenBox { size, wall } => vec![size[0], size[1], size[2], *wall],
            Self::OpenCylinder {
                radius,
                length,
                wall,
            } => vec![*radius, *length, *wall],
            Self::Mesh(_) => Vec::new(),
        }
    }

    /// The radius of a sphere about the local origin that holds the shape.
    pub fn bounding_radius(&self) -> f64 {
        match self {
            Self::Box { size } | Self::OpenBox { size, .. } => {
                0.5 * (size[0] * size[0] + size[1] * size[1] + size[2] * size[2]).sqrt()
            }
            Self::Cylinder { radius, length } | Self::OpenCylinder { radius, length, .. } => {
                (radius * radius + 0.25 * length * length).sqrt()
            }
            Self::Capsule { radius, length } => radius + 0.5 * length,
            Self::Sphere { radius } => *radius,
            Self::Mesh(m) => m
                .vertices
                .iter()
                .map(|v| {
                    let [x, y, z] = v.map(f64::from);
                    (x * x + y * y + z * z).sqrt()
                })
                .fold(0.0, f64::max),
        }
    }
}

/// One thing to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawItem {
    /// What errors call the item (`object bowl`, `link hand`).
    pub label: String,
    pub shape: ItemShape,
    /// Where the shape's local frame lies in the world (z up, metres).
    pub world_from_local: Isometry3<f64>,
    /// sRGB colour; alpha below 1 blends the item over what is behind it (and such an item
    /// casts no shadow).
    pub rgba: [f32; 4],
}

/// One particle, drawn as a small sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParticleInstance {
    /// Centre in the world frame (metres).
    pub position: [f32; 3],
    /// Radius (metres).
    pub radius: f32,
    /// sRGB colour (opaque).
    pub rgba: [f32; 4],
}

/// A frame: a camera, items, particles, the floor grid and the background.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameDesc {
    pub camera: Camera,
    /// Solid items; translucent ones are drawn after the opaque ones, far to near.
    pub items: Vec<DrawItem>,
    /// Particles, drawn as instanced low-polygon spheres.
    pub particles: Vec<ParticleInstance>,
    /// Draw a floor with a grid (1 m and 0.25 m lines) at height `grid_z`.
    pub grid: bool,
    pub grid_z: f64,
    /// sRGB background colour.
    pub background: [f32; 4],
}

impl FrameDesc {
    /// An empty frame seen by `camera`: no grid, a light grey-blue background.
    pub fn new(camera: Camera) -> Self {
        Self {
            camera,
            items: Vec::new(),
            particles: Vec::new(),
            grid: false,
            grid_z: 0.0,
            background: [0.78, 0.82, 0.87, 1.0],
        }
    }

    /// Checks the camera and that every pose, size and colour is finite (and sizes positive),
    /// naming the first item that is not. (Mesh contents are checked when first uploaded.)
    pub fn validate(&self) -> Result<(), RenderError> {
        self.camera.validate()?;
        if !self.grid_z.is_finite() || !self.background.iter().all(|c| c.is_finite()) {
            return Err(RenderError::InvalidItem {
                item: "frame".into(),
                message: "the grid height and the background must be finite".into(),
            });
        }
        for item in &self.items {
            let bad = |message: &str| RenderError::InvalidItem {
                item: item.label.clone(),
                message: message.into(),
            };
            let iso = &item.world_from_local;
            let pose_finite = iso.translation.vector.iter().all(|x| x.is_finite())
                && iso.rotation.coords.iter().all(|x| x.is_finite());
            if !pose_finite {
                return Err(bad("the pose is not finite"));
            }
            let params = item.shape.params();
            if params.iter().any(|x| !x.is_finite() || *x <= 0.0) {
                return Err(bad("every size must be a positive finite number"));
            }
            if !item.rgba.iter().all(|c| c.is_finite()) {
                return Err(bad("the colour is not finite"));
            }
        }
        for (i, p) in self.particles.iter().enumerate() {
            let finite = p.position.iter().chain(&p.rgba).all(|x| x.is_finite());
            if !finite || !p.radius.is_finite() || p.radius <= 0.0 {
                return Err(RenderError::InvalidItem {
                    item: format!("particle {i}"),
                    message: "position, radius and colour must be finite, the radius positive"
                        .into(),
                });
            }
        }
        Ok(())
    }
}
