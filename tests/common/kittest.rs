//! The studio in egui_kittest, as the studio's UI tests drive it: a 1440x900 window on wgpu
//! (lavapipe without a GPU), its background work waited for, snapshots in screenshots/.

use egui::Vec2;
use egui_kittest::{Harness, SnapshotOptions};
use sous::ui::{Studio, StudioApp};

/// The studio in a harness, its first frames drawn and its background work done.
pub fn harness(studio: Studio) -> Harness<'static, StudioApp> {
    let mut h = Harness::builder()
        .with_size(Vec2::new(1440.0, 900.0))
        .with_max_steps(50)
        // A frame is a tenth of a second of the studio's clocks (video, preview, messages).
        .with_step_dt(0.1)
        .wgpu()
        .build_eframe(move |cc| StudioApp::new(cc, studio));
    settle(&mut h);
    h
}

/// Runs frames until the studio's background work (planning, simulating, the video's frame
/// at the playhead) is done.
pub fn settle(h: &mut Harness<'static, StudioApp>) {
    h.run_steps(2);
    h.state_mut().studio.wait_background();
    h.run_steps(3);
}

/// Compares the window with `screenshots/NAME.png` (`UPDATE_SNAPSHOTS=1` writes it).
pub fn snapshot(h: &mut Harness<'static, StudioApp>, name: &str) {
    h.snapshot_options(
        name,
        &SnapshotOptions::new()
            .output_path(super::root().join("screenshots"))
            .threshold(2.0)
            .max_failed_pixels(400),
    );
}
