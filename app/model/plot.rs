//! The loss curve PNG written next to a checkpoint: the training loss per epoch (blue) and,
//! when there is validation data, the validation METEOR (orange, on its own 0..1 scale).

use std::path::Path;

use image::{Rgb, RgbImage};

use super::train::EpochLog;
use crate::fsutil::{self, FileError};

const W: u32 = 640;
const H: u32 = 360;
const MARGIN: f32 = 24.0;

fn line(img: &mut RgbImage, (x0, y0): (f32, f32), (x1, y1): (f32, f32), colour: Rgb<u8>) {
    let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
    for i in 0..=steps {
        let t = i as f32 / steps as f32;
        let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let (px, py) = (x as i64 + dx, y as i64 + dy);
            if px >= 0 && py >= 0 && (px as u32) < W && (py as u32) < H {
                img.put_pixel(px as u32, py as u32, colour);
            }
        }
    }
}

fn series(img: &mut RgbImage, values: &[f64], lo: f64, hi: f64, colour: Rgb<u8>) {
    let n = values.len();
    let span = (hi - lo).max(1e-12);
    let point = |i: usize, v: f64| {
        let x = MARGIN
            + (W as f32 - 2.0 * MARGIN)
                * if n > 1 {
                    i as f32 / (n - 1) as f32
                } else {
                    0.5
                };
        let y = H as f32 - MARGIN - (H as f32 - 2.0 * MARGIN) * ((v - lo) / span) as f32;
        (x, y)
    };
    for i in 0..n {
        let p = point(i, values[i]);
        if i + 1 < n {
            line(img, p, point(i + 1, values[i + 1]), colour);
        }
        line(img, (p.0 - 2.0, p.1), (p.0 + 2.0, p.1), colour);
    }
}

/// Draws the curves of `logs` to `path` (atomically).
pub fn loss_curve(path: &Path, logs: &[EpochLog]) -> Result<(), FileError> {
    let mut img = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
    let grey = Rgb([160, 160, 160]);
    let (l, r, t, b) = (MARGIN, W as f32 - MARGIN, MARGIN, H as f32 - MARGIN);
    line(&mut img, (l, b), (r, b), grey);
    line(&mut img, (l, t), (l, b), grey);
    let losses: Vec<f64> = logs.iter().map(|e| e.loss).collect();
    let hi = losses.iter().copied().fold(f64::MIN, f64::max);
    if !losses.is_empty() {
        series(&mut img, &losses, 0.0, hi.max(1e-9), Rgb([31, 119, 180]));
    }
    let meteor: Vec<f64> = logs
        .iter()
        .filter_map(|e| e.val.as_ref().map(|s| s.meteor))
        .collect();
    if meteor.len() == logs.len() && !meteor.is_empty() {
        series(&mut img, &meteor, 0.0, 1.0, Rgb([255, 127, 14]));
    }
    fsutil::write_png(path, &img)
}
