//! The built-in visual descriptor: no learned weights, cheap, deterministic. Each frame is
//! scaled to 160x96 and described by
//! - a joint HSV colour histogram (8 hue x 4 saturation x 4 value bins, square-rooted shares),
//! - a 4x4 grid of gradient-orientation histograms (8 unsigned orientations per cell,
//!   magnitude-weighted, each cell L2-normalised),
//! - a 16x12 grey thumbnail, normalised to zero mean and unit deviation.
//!
//! A feature step averages these over its sampled frames and adds motion: the mean absolute
//! grey difference between consecutive samples on a 4x4 grid.

use image::RgbImage;

/// The size frames are scaled to before they are described.
pub const DESCRIPTOR_WIDTH: u32 = 160;
pub const DESCRIPTOR_HEIGHT: u32 = 96;
/// Frames sampled per feature step, evenly inside it.
pub const SAMPLES_PER_STEP: usize = 4;
const COLOUR_BINS: usize = 8 * 4 * 4;
const GRID: usize = 4;
const ORIENTATIONS: usize = 8;
const GRADIENT_BINS: usize = GRID * GRID * ORIENTATIONS;
const THUMB_W: usize = 16;
const THUMB_H: usize = 12;
const THUMB_BINS: usize = THUMB_W * THUMB_H;
const MOTION_BINS: usize = GRID * GRID;
/// The width of a visual feature row.
pub const VISUAL_DIM: usize = COLOUR_BINS + GRADIENT_BINS + THUMB_BINS + MOTION_BINS;
/// What features.json calls this extractor.
pub const VISUAL_EXTRACTOR: &str =
    "sous-visual/1 (HSV histogram 128, gradient grid 128, thumbnail 192, motion 16)";

/// One frame's descriptor, and its grey image for the motion term.
#[derive(Debug, Clone)]
pub struct FrameDescriptor {
    /// Colour, gradients and thumbnail (`VISUAL_DIM - 16` values).
    pub appearance: Vec<f32>,
    grey: Vec<f32>,
    width: usize,
    height: usize,
}

/// Describes one frame (any size; [`DESCRIPTOR_WIDTH`] x [`DESCRIPTOR_HEIGHT`] is expected).
pub fn describe(image: &RgbImage) -> FrameDescriptor {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let mut colour = [0.0f32; COLOUR_BINS];
    let mut grey = vec![0.0f32; w * h];
    for (i, p) in image.pixels().enumerate() {
        let [r, g, b] = p.0.map(|c| f32::from(c) / 255.0);
        grey[i] = 0.299 * r + 0.587 * g + 0.114 * b;
        let max = r.max(g).max(b);
        let c = max - r.min(g).min(b);
        let s = if max > 0.0 { c / max } else { 0.0 };
        let hue = if c <= 0.0 {
            0.0
        } else if max == r {
            ((g - b) / c).rem_euclid(6.0)
        } else if max == g {
            (b - r) / c + 2.0
        } else {
            (r - g) / c + 4.0
        };
        let hb = ((hue / 6.0 * 8.0) as usize).min(7);
        let sb = ((s * 4.0) as usize).min(3);
        let vb = ((max * 4.0) as usize).min(3);
        colour[hb * 16 + sb * 4 + vb] += 1.0;
    }
    let total = (w * h).max(1) as f32;
    let mut appearance = Vec::with_capacity(VISUAL_DIM - MOTION_BINS);
    appearance.extend(colour.iter().map(|c| (c / total).sqrt()));

    let mut gradients = [0.0f32; GRADIENT_BINS];
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let gx = grey[y * w + x + 1] - grey[y * w + x - 1];
            let gy = grey[(y + 1) * w + x] - grey[(y - 1) * w + x];
            let magnitude = (gx * gx + gy * gy).sqrt();
            if magnitude <= 0.0 {
                continue;
            }
            let angle = gy.atan2(gx).rem_euclid(std::f32::consts::PI);
            let bin = ((angle / std::f32::consts::PI * ORIENTATIONS as f32) as usize)
                .min(ORIENTATIONS - 1);
            let cell = (y * GRID / h) * GRID + x * GRID / w;
            gradients[cell * ORIENTATIONS + bin] += magnitude;
        }
    }
    for cell in gradients.chunks_mut(ORIENTATIONS) {
        let norm = (cell.iter().map(|v| v * v).sum::<f32>() + 1e-6).sqrt();
        for v in cell {
            *v /= norm;
        }
    }
    appearance.extend_from_slice(&gradients);

    let mut thumb = [0.0f32; THUMB_BINS];
    let mut counts = [0u32; THUMB_BINS];
    for y in 0..h {
        for x in 0..w {
            let t = (y * THUMB_H / h) * THUMB_W + x * THUMB_W / w;
            thumb[t] += grey[y * w + x];
            counts[t] += 1;
        }
    }
    for (t, n) in thumb.iter_mut().zip(counts) {
        *t /= n.max(1) as f32;
    }
    let mean = thumb.iter().sum::<f32>() / THUMB_BINS as f32;
    let deviation = (thumb.iter().map(|t| (t - mean).powi(2)).sum::<f32>() / THUMB_BINS as f32)
        .sqrt()
        .max(1e-2);
    appearance.extend(thumb.iter().map(|t| (t - mean) / deviation));
    FrameDescriptor {
        appearance,
        grey,
        width: w,
        height: h,
    }
}

/// Mean absolute grey difference between two frames, per cell of a 4x4 grid.
pub fn motion(a: &FrameDescriptor, b: &FrameDescriptor) -> [f32; MOTION_BINS] {
    let mut sums = [0.0f32; MOTION_BINS];
    let mut counts = [0u32; MOTION_BINS];
    if a.width != b.width || a.height != b.height {
        return sums;
    }
    let (w, h) = (a.width, a.height);
    for y in 0..h {
        for x in 0..w {
            let cell = (y * GRID / h) * GRID + x * GRID / w;
            sums[cell] += (a.grey[y * w + x] - b.grey[y * w + x]).abs();
            counts[cell] += 1;
        }
    }
    for (s, n) in sums.iter_mut().zip(counts) {
        *s /= n.max(1) as f32;
    }
    sums
}

/// Builds feature rows from frames sampled in order, [`SAMPLES_PER_STEP`] per step.
#[derive(Default)]
pub struct StepAccumulator {
    appearance: Vec<f32>,
    motion: [f32; MOTION_BINS],
    samples: usize,
    pairs: usize,
    previous: Option<FrameDescriptor>,
}

impl StepAccumulator {
    /// Adds the next sampled frame of the current step.
    pub fn add(&mut self, frame: FrameDescriptor) {
        if self.appearance.is_empty() {
            self.appearance = vec![0.0; frame.appearance.len()];
        }
        for (a, v) in self.appearance.iter_mut().zip(&frame.appearance) {
            *a += v;
        }
        if let Some(previous) = &self.previous {
            for (m, v) in self.motion.iter_mut().zip(motion(previous, &frame)) {
                *m += v;
            }
            self.pairs += 1;
        }
        self.samples += 1;
        self.previous = Some(frame);
    }

    /// The finished row of the current step; the next step's motion starts from its last frame.
    pub fn finish_step(&mut self) -> Vec<f32> {
        let n = self.samples.max(1) as f32;
        let mut row: Vec<f32> = self.appearance.iter().map(|a| a / n).collect();
        row.resize(VISUAL_DIM - MOTION_BINS, 0.0);
        let pairs = self.pairs.max(1) as f32;
        row.extend(self.motion.iter().map(|m| m / pairs));
        self.appearance.iter_mut().for_each(|a| *a = 0.0);
        self.motion = [0.0; MOTION_BINS];
        self.samples = 0;
        self.pairs = 0;
        row
    }
}

/// The times at which step `k` samples its frames.
pub fn sample_times(k: usize, step_secs: f64) -> [f64; SAMPLES_PER_STEP] {
    std::array::from_fn(|j| (k as f64 + (j as f64 + 0.5) / SAMPLES_PER_STEP as f64) * step_secs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(f: impl Fn(u32, u32) -> [u8; 3]) -> RgbImage {
        RgbImage::from_fn(DESCRIPTOR_WIDTH, DESCRIPTOR_HEIGHT, |x, y| {
            image::Rgb(f(x, y))
        })
    }

    #[test]
    fn colour_edges_and_motion_are_seen() {
        let red = describe(&image(|_, _| [220, 20, 20]));
        let blue = describe(&image(|_, _| [20, 20, 220]));
        assert_ne!(
            red.appearance[..COLOUR_BINS],
            blue.appearance[..COLOUR_BINS]
        );
        // A flat frame has no gradients; a vertical edge has horizontal gradients only.
        assert!(
            red.appearance[COLOUR_BINS..COLOUR_BINS + GRADIENT_BINS]
                .iter()
                .all(|&g| g == 0.0)
        );
        let edge = describe(&image(
            |x, _| if x < 80 { [0, 0, 0] } else { [255, 255, 255] },
        ));
        let grads = &edge.appearance[COLOUR_BINS..COLOUR_BINS + GRADIENT_BINS];
        let horizontal: f32 = grads.chunks(ORIENTATIONS).map(|c| c[0]).sum();
        let others: f32 = grads
            .chunks(ORIENTATIONS)
            .map(|c| c[1..].iter().sum::<f32>())
            .sum();
        assert!(horizontal > 1.0 && others < 1e-3, "{horizontal} {others}");
        assert!(motion(&red, &red).iter().all(|&m| m == 0.0));
        assert!(motion(&red, &blue).iter().all(|&m| m > 0.1));

        let mut acc = StepAccumulator::default();
        acc.add(red.clone());
        acc.add(blue);
        let row = acc.finish_step();
        assert_eq!(row.len(), VISUAL_DIM);
        assert!(row[VISUAL_DIM - 1] > 0.1);
    }
}
