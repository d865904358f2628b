//! MP4 videos of rendered frames.
//!
//! Frames are piped as raw RGBA into the `ffmpeg` command-line program rather than encoded by
//! a linked library: ffmpeg is Debian-packaged, needs no build-time C toolchain or bindgen,
//! and offers H.264 through libx264 under its own licence in a separate process. Where ffmpeg
//! lacks libx264, its built-in MPEG-4 Part 2 encoder is used instead.
//!
//! The video is encoded into a temporary file in the destination folder and renamed over the
//! destination only when ffmpeg succeeds, so a failed or interrupted encode never leaves a
//! truncated file at the destination.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

/// The ffmpeg program (looked up on PATH).
const FFMPEG: &str = "ffmpeg";
/// How much of ffmpeg's error output an error carries.
const STDERR_TAIL: usize = 2000;

/// Why a video could not be written.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    #[error("ffmpeg not found: install it (apt-get install ffmpeg) to write videos")]
    FfmpegMissing,
    #[error(
        "video size {width}x{height}: width and height must be even and positive (the H.264 \
         yuv420p format halves the colour resolution)"
    )]
    OddSize { width: u32, height: u32 },
    #[error("frame rate {0}: it must be a positive number")]
    BadFps(f64),
    #[error("frame {index} is {got_w}x{got_h}, the video is {width}x{height}")]
    FrameSize {
        index: u64,
        got_w: u32,
        got_h: u32,
        width: u32,
        height: u32,
    },
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },
    #[error("ffmpeg failed writing {} ({status}): {stderr}", path.display())]
    Ffmpeg {
        path: PathBuf,
        status: String,
        stderr: String,
    },
}

/// An MP4 being written, frame by frame.
pub struct VideoWriter {
    path: PathBuf,
    width: u32,
    height: u32,
    frames: u64,
    encoder: &'static str,
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    stderr: Option<JoinHandle<Vec<u8>>>,
    /// Set by the stderr thread when ffmpeg reports that it cannot write the file (a full
    /// disk): ffmpeg itself reads on to the end, so the failure is taken from its words.
    write_failed: Arc<AtomicBool>,
    /// The file ffmpeg encodes into, held open and locked while this writer lives: a
    /// killed run's leftover (unlocked) is removed by the next writer of the same video.
    temp: Option<tempfile::NamedTempFile>,
}

/// What ffmpeg prints when writing its output fails: the encode cannot succeed any more.
const WRITE_FAILURES: &[&str] = &[
    "No space left on device",
    "Disk quota exceeded",
    "File too large",
    "Input/output error",
    "av_interleaved_write_frame()",
    "Error writing trailer",
    "Error closing file",
];

/// Which H.264-or-fallback encoder ffmpeg offers.
fn pick_encoder() -> Result<&'static str, VideoError> {
    let out = Command::new(FFMPEG)
        .args(["-hide_banner", "-encoders"])
        .stdin(Stdio::null())
        .output()
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => VideoError::FfmpegMissing,
            _ => VideoError::Io {
                path: PathBuf::from(FFMPEG),
                message: format!("cannot run ffmpeg: {e}"),
            },
        })?;
    let list = String::from_utf8_lossy(&out.stdout);
    let has = |name: &str| {
        list.lines()
            .any(|l| l.split_whitespace().nth(1) == Some(name))
    };
    Ok(if has("libx264") { "libx264" } else { "mpeg4" })
}

fn tail(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(bytes);
    let text = text.trim();
    let start = text
        .char_indices()
        .map(|(i, _)| i)
        .find(|&i| text.len() - i <= STDERR_TAIL)
        .unwrap_or(text.len());
    text[start..].to_string()
}

impl VideoWriter {
    /// Starts ffmpeg writing an MP4 of `width` x `height` (both even) at `fps` to `path`.
    pub fn create(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self, VideoError> {
        Self::create_with_audio(path, width, height, fps, None)
    }

    /// As `create`, with a sound track from an audio file (AAC in the MP4).
    pub fn create_with_audio(
        path: &Path,
        width: u32,
        height: u32,
        fps: f64,
        audio: Option<&Path>,
    ) -> Result<Self, VideoError> {
        if width == 0 || height == 0 || !width.is_multiple_of(2) || !height.is_multiple_of(2) {
            return Err(VideoError::OddSize { width, height });
        }
        if !fps.is_finite() || fps <= 0.0 {
            return Err(VideoError::BadFps(fps));
        }
        let encoder = pick_encoder()?;
        let io = |message: String| VideoError::Io {
            path: path.to_path_buf(),
            message,
        };
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let stem = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "video".into());
        crate::fsutil::refuse_special(path).map_err(|e| io(e.source.to_string()))?;
        let prefix = format!(".{stem}.");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".part");
        // The finished video gets a new file's usual mode (0666 less the umask), not the
        // temporary file's 0600.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            builder.permissions(std::fs::Permissions::from_mode(0o666));
        }
        let temp = builder
            .tempfile_in(dir)
            .map_err(|e| io(format!("cannot create a temporary file next to it: {e}")))?;
        // Locked while this writer lives (the lock is on this process's open file, which
        // ffmpeg does not inherit); what killed runs left beside the video goes now.
        let _ = temp.as_file().try_lock();
        crate::fsutil::remove_stale_with_suffix(path, ".part");
        let mut cmd = Command::new(FFMPEG);
        cmd.args(["-hide_banner", "-loglevel", "error", "-f", "rawvideo"])
            .args(["-pix_fmt", "rgba", "-s", &format!("{width}x{height}")])
            .args(["-r", &format!("{fps}"), "-i", "-"]);
        if let Some(audio) = audio {
            cmd.arg("-i")
                .arg(audio)
                .args(["-c:a", "aac", "-b:a", "64k"]);
        }
        cmd.args(["-c:v", encoder]);
        if encoder == "mpeg4" {
            // The MPEG-4 encoder's default bit rate is too low for sharp edges.
            cmd.args(["-q:v", "3"]);
        }
        cmd.args([
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
            "-f",
            "mp4",
            "-y",
        ])
        .arg(temp.path())
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
        let mut child = cmd.spawn().map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => VideoError::FfmpegMissing,
            _ => io(format!("cannot start ffmpeg: {e}")),
        })?;
        let stdin = child.stdin.take();
        // ffmpeg's stderr is drained on a thread so that a chatty ffmpeg cannot block on a
        // full pipe while this side blocks writing frames.
        let write_failed = Arc::new(AtomicBool::new(false));
        let failed = write_failed.clone();
        let stderr = child.stderr.take().map(|s| {
            std::thread::spawn(move || {
                let mut buf = Vec::new();
                let mut reader = std::io::BufReader::new(s);
                let mut line = Vec::new();
                while reader.read_until(b'\n', &mut line).is_ok_and(|n| n > 0) {
                    let text = String::from_utf8_lossy(&line);
                    if WRITE_FAILURES.iter().any(|w| text.contains(w)) {
                        failed.store(true, Ordering::Relaxed);
                    }
                    // Only the tail is ever shown: the buffer keeps the last of it.
                    buf.extend_from_slice(&line);
                    if buf.len() > 1 << 20 {
                        buf.drain(..buf.len() - (1 << 19));
                    }
                    line.clear();
                }
                buf
            })
        });
        Ok(Self {
            path: path.to_path_buf(),
            width,
            height,
            frames: 0,
            encoder,
            child: Some(child),
            stdin,
            stderr,
            write_failed,
            temp: Some(temp),
        })
    }

    /// The ffmpeg encoder in use (`libx264` or `mpeg4`).
    pub fn encoder(&self) -> &str {
        self.encoder
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Appends one frame (it must have the video's size).
    pub fn write_frame(&mut self, frame: &image::RgbaImage) -> Result<(), VideoError> {
        if frame.width() != self.width || frame.height() != self.height {
            return Err(VideoError::FrameSize {
                index: self.frames,
                got_w: frame.width(),
                got_h: frame.height(),
                width: self.width,
                height: self.height,
            });
        }
        if self.write_failed.load(Ordering::Relaxed) {
            // The first frame after ffmpeg could not write: stop it rather than render the
            // rest of the video for nothing.
            self.stdin = None;
            if let Some(c) = self.child.as_mut() {
                let _ = c.kill();
                let _ = c.wait();
            }
            return Err(self.failure("could not write the video".into()));
        }
        let Some(stdin) = self.stdin.as_mut() else {
            return Err(self.failure("ffmpeg's input is closed".into()));
        };
        if let Err(e) = stdin.write_all(frame.as_raw()) {
            // ffmpeg exited: its own message says why better than the broken pipe does.
            self.stdin = None;
            let status = self
                .child
                .as_mut()
                .and_then(|c| c.wait().ok())
                .map_or_else(|| e.to_string(), |s| s.to_string());
            return Err(self.failure(status));
        }
        self.frames += 1;
        Ok(())
    }

    fn failure(&mut self, status: String) -> VideoError {
        let stderr = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .map(|b| tail(&b))
            .unwrap_or_default();
        VideoError::Ffmpeg {
            path: self.path.clone(),
            status,
            stderr,
        }
    }

    /// Closes the input, waits for ffmpeg, and moves the finished video to its path.
    pub fn finish(mut self) -> Result<PathBuf, VideoError> {
        drop(self.stdin.take());
        let status = match self.child.take() {
            Some(mut c) => c.wait().map_err(|e| VideoError::Io {
                path: self.path.clone(),
                message: format!("waiting for ffmpeg: {e}"),
            })?,
            None => return Err(self.failure("ffmpeg is not running".into())),
        };
        if !status.success() {
            return Err(self.failure(status.to_string()));
        }
        // ffmpeg can exit 0 with a file it could not finish writing (a full disk while its
        // last buffer and trailer are written): its words say so.
        let stderr = self.stderr.take().and_then(|h| h.join().ok());
        if self.write_failed.load(Ordering::Relaxed) {
            return Err(VideoError::Ffmpeg {
                path: self.path.clone(),
                status: "could not write the video".into(),
                stderr: stderr.map(|b| tail(&b)).unwrap_or_default(),
            });
        }
        let temp = self.temp.take().ok_or_else(|| VideoError::Io {
            path: self.path.clone(),
            message: "the temporary file is gone".into(),
        })?;
        crate::fsutil::refuse_special(&self.path).map_err(|e| VideoError::Io {
            path: self.path.clone(),
            message: e.source.to_string(),
        })?;
        temp.persist(&self.path).map_err(|e| VideoError::Io {
            path: self.path.clone(),
            message: format!("cannot move the finished video into place: {}", e.error),
        })?;
        Ok(self.path.clone())
    }
}

impl Drop for VideoWriter {
    /// An unfinished video is abandoned: ffmpeg is stopped and the temporary file removed
    /// (by `TempPath`'s own drop).
    fn drop(&mut self) {
        drop(self.stdin.take());
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
