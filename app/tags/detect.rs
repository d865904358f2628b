//! Detecting tags in a grey image with AprilTag 3 (the `apriltag` crate), and each tag's
//! pose from the camera's intrinsics: the detector and pose estimation of
//! `pupil_apriltags.Detector` with its defaults (decimation 2, no blur, edge refinement,
//! sharpening 0.25, 2 bits corrected), one detector per family as it has.

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};

use super::TagError;
use super::camera::CameraModel;
use crate::scene::TagFamily;

/// The smallest width and height a picture is searched for tags in.
pub const MIN_SIDE: usize = 16;

/// The chunks of a PNG file that its pixels need (header, palette, transparency, image data,
/// end): what is decoded. The others are metadata a tag detector has no use for, and some
/// are compressed without a bound: a 1.3 MB colour profile (iCCP) inflated to 1.3 GB.
const PNG_PIXEL_CHUNKS: [&[u8; 4]; 5] = [b"IHDR", b"PLTE", b"tRNS", b"IDAT", b"IEND"];

/// A PNG file's bytes with only [`PNG_PIXEL_CHUNKS`] kept (each chunk as it was, with its
/// CRC); anything else (a JPEG, a damaged PNG) is returned as it is, for the decoder to judge.
fn png_pixels_only(bytes: &[u8]) -> std::borrow::Cow<'_, [u8]> {
    const SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
    if !bytes.starts_with(SIGNATURE) {
        return std::borrow::Cow::Borrowed(bytes);
    }
    let mut out = SIGNATURE.to_vec();
    let mut at = SIGNATURE.len();
    let mut dropped = false;
    while at + 12 <= bytes.len() {
        let len =
            u32::from_be_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]) as usize;
        let Some(end) = at.checked_add(12 + len).filter(|&e| e <= bytes.len()) else {
            break;
        };
        let kind = &bytes[at + 4..at + 8];
        if PNG_PIXEL_CHUNKS.iter().any(|k| k.as_slice() == kind) {
            out.extend_from_slice(&bytes[at..end]);
        } else {
            dropped = true;
        }
        at = end;
        if kind == b"IEND" {
            break;
        }
    }
    if dropped {
        std::borrow::Cow::Owned(out)
    } else {
        std::borrow::Cow::Borrowed(bytes)
    }
}

/// An 8-bit grey image, row by row.
pub type GrayImage = image::GrayImage;

/// Reads a PNG or JPEG photo as grey (the image crate's Rec. 709 luma), checking its size.
pub fn load_gray(path: &Path) -> Result<GrayImage, TagError> {
    Ok(load_image(path)?.into_luma8())
}

/// Reads a PNG or JPEG photo, checking its size before decoding it.
pub fn load_image(path: &Path) -> Result<image::DynamicImage, TagError> {
    let bytes = crate::fsutil::read_input(path, crate::limits::IMAGE)?;
    let bad = |message: String| TagError::Image {
        path: path.to_path_buf(),
        message,
    };
    // Metadata is dropped first: reading even the dimensions parses every chunk before the
    // pixels.
    let pixels = png_pixels_only(&bytes);
    let reader = image::ImageReader::new(std::io::Cursor::new(&*pixels))
        .with_guessed_format()
        .map_err(|e| bad(e.to_string()))?;
    if reader.format().is_none() {
        return Err(bad(
            "its first bytes are not those of a PNG or JPEG file".into()
        ));
    }
    let (w, h) = reader.into_dimensions().map_err(|e| bad(e.to_string()))?;
    let max = crate::limits::IMAGE_PIXELS;
    if w == 0 || h == 0 || w > max || h > max {
        return Err(bad(format!(
            "{w}x{h} pixels; sous reads photos of 1 to {max} pixels a side"
        )));
    }
    let most = crate::limits::IMAGE_MEGAPIXELS * 1_000_000;
    if u64::from(w) * u64::from(h) > most {
        return Err(bad(format!(
            "{w}x{h} pixels, more than the {} megapixels sous reads of a photo",
            crate::limits::IMAGE_MEGAPIXELS
        )));
    }
    // What the decoder may allocate, metadata included (a PNG's compressed colour profile
    // can inflate to gigabytes): the largest picture's pixels with room to spare.
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(max);
    limits.max_image_height = Some(max);
    limits.max_alloc = Some(crate::limits::IMAGE_DECODE_BYTES);
    let mut reader = image::ImageReader::new(std::io::Cursor::new(&*pixels))
        .with_guessed_format()
        .map_err(|e| bad(e.to_string()))?;
    reader.limits(limits);
    reader.decode().map_err(|e| bad(e.to_string()))
}

/// A tag found in an image.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub family: TagFamily,
    pub id: u32,
    /// Bits corrected to read the code (0 is a clean read).
    pub hamming: u32,
    /// How far the darkest white and lightest black cells are from the threshold: low
    /// values are doubtful reads.
    pub decision_margin: f32,
    /// Pixels from the top-left corner of the image (the centre of pixel (0, 0) is at
    /// (0.5, 0.5)).
    pub center: [f64; 2],
    /// The black square's corners in the image: its bottom-left, bottom-right, top-right and
    /// top-left corners as the tag is read (AprilTag's order).
    pub corners: [[f64; 2]; 4],
    /// The tag's pose in the camera, when the camera and the tag's size are known.
    pub pose: Option<TagPose>,
}

/// Where a tag is seen from the camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagPose {
    /// The tag's frame (`scene::Tag`: +z out of its face) in the camera's (+z forward, +y down).
    pub camera_from_tag: Isometry3<f64>,
    /// The tag's size the pose was worked out with (metres).
    pub size: f64,
    /// AprilTag's object-space error of the pose (lower is better).
    pub error: f64,
}

/// The tag's corners in its own frame, in the order of [`Detection::corners`], for a tag of
/// `size`.
pub fn tag_corners(size: f64) -> [[f64; 3]; 4] {
    let s = 0.5 * size;
    [[-s, -s, 0.0], [s, -s, 0.0], [s, s, 0.0], [-s, s, 0.0]]
}

/// AprilTag's tag frame (+x right, +y down, +z into the tag) to sous's (+y up, +z out).
fn flip() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0))
}

/// AprilTag's detectors, one per family.
pub struct Detector {
    detectors: Vec<(TagFamily, apriltag::Detector)>,
}

impl std::fmt::Debug for Detector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let families: Vec<_> = self.detectors.iter().map(|(f, _)| *f).collect();
        f.debug_struct("Detector")
            .field("families", &families)
            .finish()
    }
}

impl Detector {
    /// A detector of `families` (one of each, in a fixed order).
    pub fn new(families: &[TagFamily]) -> Result<Self, String> {
        let mut sorted = families.to_vec();
        sorted.sort();
        sorted.dedup();
        if sorted.is_empty() {
            return Err("no tag family to look for".into());
        }
        let detectors = sorted
            .into_iter()
            .map(|family| {
                let f = match family {
                    TagFamily::Tag36h11 => apriltag::Family::tag_36h11(),
                    TagFamily::TagStandard41h12 => apriltag::Family::tag_standard_41h12(),
                };
                apriltag::DetectorBuilder::new()
                    .add_family_bits(f, 2)
                    .build()
                    .map(|d| (family, d))
                    .map_err(|e| e.to_string())
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { detectors })
    }

    /// The tags in `image`, by family then id. With a camera, each tag's pose for the size
    /// `size_of` gives it (`None`: no pose for that tag).
    pub fn detect(
        &mut self,
        image: &GrayImage,
        camera: Option<&CameraModel>,
        size_of: &dyn Fn(TagFamily, u32) -> Option<f64>,
    ) -> Result<Vec<Detection>, String> {
        let (w, h) = (image.width() as usize, image.height() as usize);
        // AprilTag's C detector reads out of bounds on pictures a few pixels high (a 100x4
        // picture crashed the process); no tag can be read in one that small anyway.
        if w < MIN_SIDE || h < MIN_SIDE {
            return Err(format!(
                "the picture is {w}x{h} pixels; tags are looked for in pictures of at least {MIN_SIDE} pixels a side"
            ));
        }
        let mut buf =
            apriltag::Image::zeros_with_alignment(w, h, apriltag::image_buf::DEFAULT_ALIGNMENT_U8)
                .map_err(|e| e.to_string())?;
        let stride = buf.stride();
        {
            let dst = buf.as_slice_mut();
            for (y, row) in image.as_raw().chunks_exact(w).enumerate() {
                dst[y * stride..y * stride + w].copy_from_slice(row);
            }
        }
        let mut out = Vec::new();
        for (family, detector) in &mut self.detectors {
            for d in detector.detect(&buf) {
                let id = d.id() as u32;
                let pose = match (camera, size_of(*family, id)) {
                    (Some(c), Some(size)) => estimate(&d, c, size),
                    _ => None,
                };
                out.push(Detection {
                    family: *family,
                    id,
                    hamming: d.hamming() as u32,
                    decision_margin: d.decision_margin(),
                    center: d.center(),
                    corners: d.corners(),
                    pose,
                });
            }
        }
        out.sort_by(|a, b| {
            (a.family, a.id)
                .cmp(&(b.family, b.id))
                .then(a.center[0].total_cmp(&b.center[0]))
        });
        Ok(out)
    }
}

fn estimate(d: &apriltag::Detection, camera: &CameraModel, size: f64) -> Option<TagPose> {
    let params = apriltag::TagParams {
        tagsize: size,
        fx: camera.fx,
        fy: camera.fy,
        cx: camera.cx,
        cy: camera.cy,
    };
    let mut estimates = d.estimate_tag_pose_orthogonal_iteration(&params, 50);
    // AprilTag's estimate_tag_pose: the better of the two solutions.
    estimates.sort_by(|a, b| a.error.total_cmp(&b.error));
    let best = estimates.into_iter().next()?;
    let r = best.pose.rotation();
    let t = best.pose.translation();
    let (r, t) = (r.data(), t.data());
    if r.len() != 9 || t.len() != 3 || r.iter().chain(t).any(|x| !x.is_finite()) {
        return None;
    }
    let m = Matrix3::from_row_slice(r);
    let rotation = Rotation3::from_matrix(&m) * flip();
    Some(TagPose {
        camera_from_tag: Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_rotation_matrix(&rotation),
        ),
        size,
        error: best.error,
    })
}
