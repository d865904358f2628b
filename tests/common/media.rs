//! Making test clips with the ffmpeg program (scripts/setup installs it).

use std::process::Command;

/// Runs the ffmpeg program quietly, overwriting outputs; a failure fails the test.
pub fn ffmpeg(args: &[&str]) {
    let status = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-y"])
        .args(args)
        .status()
        .expect("the ffmpeg program (scripts/setup installs it)");
    assert!(status.success(), "ffmpeg {args:?}");
}
