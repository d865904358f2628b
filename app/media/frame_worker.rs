//! Video frames decoded on a worker thread, ahead of the playhead: the UI says which time it
//! shows and takes the frames that are due, and never waits for a decoder. A time far from
//! what is decoded (a seek, a jump back) is found by seeking to the key frame before it and
//! decoding to the frame; nearby times ahead are reached by decoding on.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::{Frame, MediaError, VideoReader};

/// Frames decoded ahead of the one shown.
const AHEAD: usize = 8;
/// A time further ahead of the decoded frames than this is sought, not decoded to.
const DECODE_ON_SECS: f64 = 1.0;
/// Times this close count as the same.
const EPS: f64 = 1e-6;

/// A frame the worker decoded; `sought_for` is the time it was sought for (the frame shown
/// at that time, which may lie before it).
struct Decoded {
    frame: Frame,
    sought_for: Option<f64>,
}

#[derive(Default)]
struct State {
    /// The time the UI shows.
    want: f64,
    /// Frames decoded, in presentation order.
    queue: VecDeque<Decoded>,
    /// The time of the last frame decoded (the end of what is known).
    head: Option<f64>,
    /// The time of the frame the UI took last.
    shown: Option<f64>,
    /// The stream ended after `head`.
    at_end: bool,
    /// The time last sought for.
    sought: Option<f64>,
    error: Option<MediaError>,
    stop: bool,
}

struct Shared {
    state: Mutex<State>,
    wake: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A worker that panicked leaves the state as it was; it is still consistent.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A video file decoded on its own thread for display.
pub struct FrameWorker {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    /// The frame shown now.
    shown: Option<Frame>,
    /// The time the frame shown was sought for, if it was.
    shown_for: Option<f64>,
    /// Frames taken from the worker so far (the frame shown changes with it).
    taken: u64,
}

impl FrameWorker {
    /// Opens `path` (errors opening it come back here) and starts decoding from the start.
    pub fn open(path: &Path) -> Result<Self, MediaError> {
        let shared = Arc::new(Shared {
            state: Mutex::new(State::default()),
            wake: Condvar::new(),
        });
        let worker = Arc::clone(&shared);
        // The reader lives on the thread (FFmpeg's scaler cannot move between threads);
        // whether it opened comes back here.
        let (opened, open_result) = std::sync::mpsc::channel();
        let file = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("video decoding".into())
            .spawn(move || match VideoReader::open(&file) {
                Ok(reader) => {
                    let _ = opened.send(Ok(()));
                    run(reader, &worker);
                }
                Err(e) => {
                    let _ = opened.send(Err(e));
                }
            })
            .map_err(|e| MediaError::Decode {
                path: path.to_path_buf(),
                message: format!("cannot start the decoding thread: {e}"),
            })?;
        let opened = open_result.recv().unwrap_or_else(|_| {
            Err(MediaError::Decode {
                path: path.to_path_buf(),
                message: "the decoding thread stopped while opening the file".into(),
            })
        });
        if let Err(e) = opened {
            let _ = thread.join();
            return Err(e);
        }
        Ok(Self {
            shared,
            thread: Some(thread),
            shown: None,
            shown_for: None,
            taken: 0,
        })
    }

    /// Shows time `t`: the newest frame due by then, if one came since the last call
    /// ([`Self::frames_taken`] counts the changes).
    pub fn show(&mut self, t: f64) -> Result<(), MediaError> {
        let t = if t.is_finite() { t.max(0.0) } else { 0.0 };
        let mut state = self.shared.lock();
        if let Some(e) = state.error.take() {
            return Err(e);
        }
        if (state.want - t).abs() > EPS {
            state.want = t;
            // A seek answers only the time it was for while that time is shown: once the
            // playhead moves, coming back to it (after playing on) is sought again.
            state.sought = None;
            self.shared.wake.notify_all();
        }
        let taken_before = self.taken;
        while let Some(front) = state.queue.front() {
            let sought_here = front.sought_for.is_some_and(|w| (w - t).abs() <= EPS);
            if !(sought_here || front.frame.time_secs <= t + EPS) {
                break;
            }
            let d = state.queue.pop_front().expect("front exists");
            state.shown = Some(d.frame.time_secs);
            self.shown = Some(d.frame);
            self.shown_for = d.sought_for;
            self.taken += 1;
        }
        if self.taken != taken_before {
            self.shared.wake.notify_all();
        }
        Ok(())
    }

    /// The frame shown now.
    pub fn frame(&self) -> Option<&Frame> {
        self.shown.as_ref()
    }

    /// How many frames have been taken for showing: a display that drew the frame when this
    /// was `n` is out of date while it is not `n`, whoever (`show` or `settle`) took them.
    pub fn frames_taken(&self) -> u64 {
        self.taken
    }

    /// Waits (at most `timeout`) until the frame shown is the one for `t`: screenshots and
    /// tests draw the right frame, not the one before it. Returns whether it is.
    pub fn settle(&mut self, t: f64, timeout: Duration) -> Result<bool, MediaError> {
        let until = Instant::now() + timeout;
        loop {
            self.show(t)?;
            if self.is_settled(t) {
                return Ok(true);
            }
            if Instant::now() >= until {
                return Ok(false);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Whether the frame shown is the one for `t`: due by then (or sought for it), and the
    /// next one decoded is later (or the stream ended).
    fn is_settled(&self, t: f64) -> bool {
        let Some(shown) = &self.shown else {
            return false;
        };
        let due =
            shown.time_secs <= t + EPS || self.shown_for.is_some_and(|w| (w - t).abs() <= EPS);
        let state = self.shared.lock();
        let next_later = match state.queue.front() {
            Some(f) => f.frame.time_secs > t + EPS,
            None => state.at_end,
        };
        due && next_later && (state.want - t).abs() <= EPS
    }
}

impl Drop for FrameWorker {
    fn drop(&mut self) {
        self.shared.lock().stop = true;
        self.shared.wake.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// What the worker does next.
enum Work {
    Seek(f64),
    DecodeOn,
}

/// The worker: seeks when the time shown is far from what is decoded, else keeps
/// [`AHEAD`] frames decoded; sleeps when there is nothing to do.
fn run(mut reader: VideoReader, shared: &Shared) {
    loop {
        let work = {
            let mut state = shared.lock();
            loop {
                if state.stop {
                    return;
                }
                let want = state.want;
                // Decoded so far: from the frame shown (or the first queued) to the head.
                let low = (state.shown.into_iter())
                    .chain(state.queue.front().map(|d| d.frame.time_secs))
                    .reduce(f64::min);
                let back = low.is_some_and(|l| want + EPS < l);
                let far = state.head.is_some_and(|h| want > h + DECODE_ON_SECS) && !state.at_end;
                let sought = state.sought.is_some_and(|s| (s - want).abs() <= EPS);
                if state.head.is_none() || ((back || far) && !sought) {
                    state.sought = Some(want);
                    break Work::Seek(want);
                }
                if !state.at_end && state.queue.len() < AHEAD {
                    break Work::DecodeOn;
                }
                state = shared.wake.wait(state).unwrap_or_else(|e| e.into_inner());
            }
        };
        match work {
            Work::Seek(t) => {
                let result = reader.frame_at_and_next(t);
                let mut state = shared.lock();
                match result {
                    Ok((frame, next)) => {
                        state.queue.clear();
                        state.head = Some(frame.time_secs);
                        state.at_end = false;
                        state.queue.push_back(Decoded {
                            frame,
                            sought_for: Some(t),
                        });
                        match next {
                            Some(frame) => {
                                state.head = Some(frame.time_secs);
                                state.queue.push_back(Decoded {
                                    frame,
                                    sought_for: None,
                                });
                            }
                            None => state.at_end = true,
                        }
                    }
                    Err(e) => {
                        state.error = Some(e);
                        state.head = Some(f64::INFINITY);
                        state.at_end = true;
                    }
                }
            }
            Work::DecodeOn => {
                let result = reader.next_frame();
                let mut state = shared.lock();
                match result {
                    Ok(Some(frame)) => {
                        state.head = Some(frame.time_secs);
                        state.queue.push_back(Decoded {
                            frame,
                            sought_for: None,
                        });
                    }
                    Ok(None) => state.at_end = true,
                    Err(e) => {
                        state.error = Some(e);
                        state.at_end = true;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clip of `secs` at 25 fps with a key frame every `gop` frames.
    fn clip(dir: &Path, secs: u32, gop: u32) -> std::path::PathBuf {
        let path = dir.join("clip.mp4");
        let status = std::process::Command::new("ffmpeg")
            .args([
                "-hide_banner",
                "-loglevel",
                "error",
                "-y",
                "-f",
                "lavfi",
                "-i",
            ])
            .arg(format!("testsrc2=size=96x64:rate=25:duration={secs}"))
            .args(["-g", &gop.to_string(), "-pix_fmt", "yuv420p"])
            .arg(&path)
            .status()
            .expect("the ffmpeg program (scripts/setup installs it)");
        assert!(status.success());
        path
    }

    #[test]
    fn frames_come_from_the_worker_in_order_and_a_seek_lands_on_the_frame_for_the_time() {
        let dir = tempfile::tempdir().unwrap();
        let path = clip(dir.path(), 6, 50);
        let mut w = FrameWorker::open(&path).unwrap();
        assert!(w.settle(0.0, Duration::from_secs(10)).unwrap());
        assert_eq!(w.frame().unwrap().time_secs, 0.0);
        // Playing: each frame's time shows the frame due then.
        for k in 1..30 {
            let t = f64::from(k) * 0.02;
            assert!(w.settle(t, Duration::from_secs(10)).unwrap(), "{t}");
            let shown = w.frame().unwrap().time_secs;
            assert!(shown <= t + 1e-9 && t - shown < 0.04 + 1e-9, "{t}: {shown}");
        }
        // Far ahead (a seek between key frames), then back: the frame at each time.
        for t in [4.3, 1.17, 5.99, 0.5] {
            assert!(w.settle(t, Duration::from_secs(10)).unwrap(), "{t}");
            let shown = w.frame().unwrap().time_secs;
            let expected = (t * 25.0 + 1e-9).floor() / 25.0;
            assert!(
                (shown - expected).abs() < 1e-6,
                "{t}: {shown} vs {expected}"
            );
        }
        // Past the end: the last frame.
        assert!(w.settle(100.0, Duration::from_secs(10)).unwrap());
        assert!((w.frame().unwrap().time_secs - 5.96).abs() < 1e-6);
    }

    #[test]
    fn seeking_back_to_the_time_last_sought_after_playing_on_shows_its_frame_again() {
        let dir = tempfile::tempdir().unwrap();
        let path = clip(dir.path(), 6, 50);
        let mut w = FrameWorker::open(&path).unwrap();
        assert!(w.settle(0.0, Duration::from_secs(10)).unwrap());
        // A seek far ahead, then playing on from there.
        assert!(w.settle(4.3, Duration::from_secs(10)).unwrap());
        for k in 1..=15 {
            let t = 4.3 + f64::from(k) * 0.04;
            assert!(w.settle(t, Duration::from_secs(10)).unwrap(), "{t}");
        }
        assert!(w.frame().unwrap().time_secs > 4.8);
        // Back to the same time: its frame, not the one played to, and counted as taken.
        let taken = w.frames_taken();
        assert!(w.settle(4.3, Duration::from_secs(10)).unwrap());
        assert!(w.frames_taken() > taken);
        assert!((w.frame().unwrap().time_secs - 4.28).abs() < 1e-6);
    }

    #[test]
    fn a_file_that_is_not_a_video_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("not.mp4");
        std::fs::write(&path, b"not a video at all").unwrap();
        let e = FrameWorker::open(&path).err().expect("refused");
        assert!(e.to_string().contains("not.mp4"), "{e}");
    }
}
