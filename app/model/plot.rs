//! The loss curve PNG written next to a checkpoint (plotters): the training loss per epoch
//! on the left axis and, when there is validation data, the validation METEOR on the right
//! axis (0 to 1), with ticks, axis titles, a legend and the best epoch marked.

use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;

use super::epoch::EpochLog;
use crate::fsutil::{self, FileError};

const W: u32 = 800;
const H: u32 = 480;
const FONT: &str = "sans-serif";
const BLUE: RGBColor = RGBColor(31, 119, 180);
const ORANGE: RGBColor = RGBColor(255, 127, 14);

/// egui's own font (Ubuntu Light), registered once for plotters' text.
fn font_ready() -> bool {
    static DONE: OnceLock<bool> = OnceLock::new();
    *DONE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT)
            .is_ok()
    })
}

/// Draws the curves of `logs` into an RGB image.
pub fn loss_image(logs: &[EpochLog]) -> Result<image::RgbImage, String> {
    if !font_ready() {
        return Err("the plot's font did not load".into());
    }
    let mut buf = vec![255u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        draw(&root, logs).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    image::RgbImage::from_raw(W, H, buf).ok_or_else(|| "the plot's buffer".to_string())
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    logs: &[EpochLog],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let epochs = logs.len().max(1) as f64;
    let losses: Vec<(f64, f64)> = logs
        .iter()
        .filter(|e| e.loss.is_finite())
        .map(|e| (e.epoch as f64, e.loss))
        .collect();
    let top = losses.iter().map(|p| p.1).fold(0.0f64, f64::max);
    let top = if top > 0.0 { top * 1.05 } else { 1.0 };
    let meteor: Vec<(f64, f64)> = logs
        .iter()
        .filter_map(|e| e.val.as_ref().map(|s| (e.epoch as f64, s.meteor)))
        .collect();
    let x = 0.5..epochs + 0.5;
    let mut chart = ChartBuilder::on(root)
        .caption("Training", (FONT, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .right_y_label_area_size(if meteor.is_empty() { 0 } else { 60 })
        .build_cartesian_2d(x.clone(), 0.0..top)?
        .set_secondary_coord(x, 0.0..1.0);
    chart
        .configure_mesh()
        .x_desc("epoch")
        .y_desc("training loss")
        .x_labels(logs.len().clamp(2, 12))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.2}"))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    chart
        .draw_series(LineSeries::new(
            losses.iter().copied(),
            BLUE.stroke_width(2),
        ))?
        .label("training loss (left)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    chart.draw_series(losses.iter().map(|&p| Circle::new(p, 3, BLUE.filled())))?;
    if !meteor.is_empty() {
        chart
            .configure_secondary_axes()
            .y_desc("validation METEOR")
            .y_label_formatter(&|v| format!("{v:.1}"))
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()?;
        chart
            .draw_secondary_series(LineSeries::new(
                meteor.iter().copied(),
                ORANGE.stroke_width(2),
            ))?
            .label("validation METEOR (right)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], ORANGE.stroke_width(2)));
        chart.draw_secondary_series(meteor.iter().map(|&p| Circle::new(p, 3, ORANGE.filled())))?;
    }
    // The epoch whose checkpoint was kept.
    if let Some(best) = logs.iter().rfind(|e| e.best) {
        let at = best.epoch as f64;
        chart
            .draw_series(std::iter::once(PathElement::new(
                [(at, 0.0), (at, top)],
                BLACK.mix(0.35).stroke_width(1),
            )))?
            .label(format!("saved checkpoint (epoch {})", best.epoch))
            .legend(|(x, y)| {
                PathElement::new([(x, y), (x + 20, y)], BLACK.mix(0.35).stroke_width(1))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::MiddleRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(200, 200, 200))
        .label_font((FONT, 14))
        .draw()?;
    Ok(())
}

/// Draws the curves of `logs` to `path` (atomically).
pub fn loss_curve(path: &Path, logs: &[EpochLog]) -> Result<(), FileError> {
    let img = loss_image(logs).map_err(|e| {
        FileError::new(path, "cannot draw the loss curve", std::io::Error::other(e))
    })?;
    fsutil::write_png(path, &img)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::Scores;
    use crate::model::epoch::Mode;

    fn log(epoch: usize, loss: f64, meteor: Option<f64>, best: bool) -> EpochLog {
        EpochLog {
            epoch,
            mode: Mode::Multitask,
            loss,
            loss_actions: loss,
            loss_captions: 0.0,
            loss_weak: 0.0,
            lr: 1e-3,
            val: meteor.map(|meteor| Scores {
                bleu1: 0.0,
                bleu2: 0.0,
                meteor,
                wer: 0.0,
                action_error: 0.0,
                task_success: 0.0,
                n: 1,
            }),
            best,
        }
    }

    /// Pixels of a colour, within a tolerance for anti-aliasing.
    fn count(img: &image::RgbImage, c: RGBColor) -> usize {
        img.pixels()
            .filter(|p| {
                (p[0] as i32 - c.0 as i32).abs() < 8
                    && (p[1] as i32 - c.1 as i32).abs() < 8
                    && (p[2] as i32 - c.2 as i32).abs() < 8
            })
            .count()
    }

    #[test]
    fn both_curves_their_axes_and_a_legend_are_drawn() {
        let logs: Vec<EpochLog> = (1..=6)
            .map(|e| log(e, 3.0 / e as f64, Some(0.1 * e as f64), e == 5))
            .collect();
        let img = loss_image(&logs).unwrap();
        assert_eq!(img.dimensions(), (W, H));
        assert!(count(&img, BLUE) > 300, "the loss curve");
        assert!(count(&img, ORANGE) > 300, "the METEOR curve");
        // Text (ticks, titles, the legend) is dark grey to black, anti-aliased.
        let dark = img
            .pixels()
            .filter(|p| p[0] < 90 && p[1] < 90 && p[2] < 90)
            .count();
        assert!(dark > 2000, "{dark} dark pixels");
        // Without validation there is no orange at all, and no right axis.
        let plain: Vec<EpochLog> = (1..=3).map(|e| log(e, 1.0, None, e == 3)).collect();
        let img = loss_image(&plain).unwrap();
        assert!(count(&img, BLUE) > 100);
        assert_eq!(count(&img, ORANGE), 0);
    }

    #[test]
    fn a_single_epoch_or_a_non_finite_loss_still_draws() {
        let img = loss_image(&[log(1, f64::NAN, Some(0.5), true)]).unwrap();
        assert_eq!(img.dimensions(), (W, H));
        loss_image(&[]).unwrap();
    }
}
