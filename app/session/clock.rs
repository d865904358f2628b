//! The clock the video, the sound and the timeline share, and the sound itself: decoded off
//! the UI thread, played through kira.
//!
//! When there is sound, kira's playback position is the master clock and video frames are
//! pulled for that time; without sound (no audio track, no device, tests) the clock advances
//! with the frame time it is given.

use std::path::PathBuf;
use std::sync::Arc;

use kira::backend::Backend;
use kira::sound::static_sound::{StaticSoundData, StaticSoundHandle, StaticSoundSettings};
use kira::{AudioManager, AudioManagerSettings, DefaultBackend, Tween};

use super::job::{Handle, Job};
use crate::media::MediaError;

/// The playback speeds offered (J/K/L and the speed menu step through them).
pub const SPEEDS: [f64; 6] = [0.25, 0.5, 0.75, 1.0, 1.5, 2.0];
/// The rate the audio is decoded at for playback and the waveform.
const AUDIO_RATE: u32 = 24_000;
/// Waveform buckets per second.
const WAVE_PER_SEC: usize = 50;

/// `m:ss.cc`, as the studio shows times.
pub fn clock_text(secs: f64) -> String {
    let secs = secs.max(0.0);
    let m = (secs / 60.0).floor();
    format!("{}:{:05.2}", m as u64, secs - m * 60.0)
}

/// A time that cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a time: write seconds (83.5) or minutes and seconds (1:23.5, 0:01:23.5)")]
pub struct BadTime(pub String);

/// A typed time in seconds: `83.5`, `83.5s`, `1:23.5` or `0:01:23.5` (what [`clock_text`]
/// writes reads back).
pub fn parse_clock(text: &str) -> Result<f64, BadTime> {
    let bad = || BadTime(text.trim().to_string());
    let t = text.trim();
    let t = t.strip_suffix('s').unwrap_or(t).trim();
    let parts: Vec<&str> = t.split(':').collect();
    if parts.is_empty() || parts.len() > 3 || parts.iter().any(|p| p.trim().is_empty()) {
        return Err(bad());
    }
    let (last, whole) = parts.split_last().ok_or_else(bad)?;
    let secs: f64 = last.trim().parse().map_err(|_| bad())?;
    if !secs.is_finite() || secs < 0.0 || (!whole.is_empty() && secs >= 60.0) {
        return Err(bad());
    }
    let mut total = 0.0;
    for p in whole {
        let n: u32 = p.trim().parse().map_err(|_| bad())?;
        total = total * 60.0 + f64::from(n);
    }
    if parts.len() == 3 && whole[1].trim().parse::<u32>().is_ok_and(|m| m >= 60) {
        return Err(bad());
    }
    Ok(total * 60.0 + secs)
}

/// Audio decoded off the UI thread: samples for kira and the waveform envelope.
pub struct DecodedAudio {
    pub samples: Vec<f32>,
    pub waveform: Vec<[f32; 2]>,
}

/// Decoding the sound of a file, in the background.
pub type AudioJob = Job<Result<DecodedAudio, MediaError>>;

/// Starts decoding the audio of `path` (mono, at the playback rate) with its waveform.
pub fn decode_audio(path: PathBuf) -> AudioJob {
    Job::spawn(
        "audio decoding",
        move |h: &Handle<Result<DecodedAudio, MediaError>>| {
            let decoded = crate::media::audio(&path, AUDIO_RATE, 1).map(|samples| {
                let waveform = waveform(&samples, AUDIO_RATE as usize / WAVE_PER_SEC);
                DecodedAudio { samples, waveform }
            });
            h.send(decoded);
        },
    )
}

/// The min and max of each bucket of `bucket` samples.
pub fn waveform(samples: &[f32], bucket: usize) -> Vec<[f32; 2]> {
    samples
        .chunks(bucket.max(1))
        .map(|c| {
            c.iter()
                .fold([0.0f32, 0.0f32], |[lo, hi], &s| [lo.min(s), hi.max(s)])
        })
        .collect()
}

/// The waveform buckets per second.
pub fn waveform_rate() -> f64 {
    WAVE_PER_SEC as f64
}

/// A sound whose playback position is the master clock.
pub trait SoundClock {
    /// Where playback is (seconds).
    fn position_secs(&self) -> f64;
    fn seek(&mut self, secs: f64);
    fn set_playing(&mut self, playing: bool);
    fn set_rate(&mut self, rate: f64);
}

/// Sound output through kira, on the default output device or any other backend.
pub struct AudioOut<B: Backend = DefaultBackend> {
    manager: AudioManager<B>,
    handle: StaticSoundHandle,
}

/// Why the sound cannot be played.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SoundError {
    #[error("no audio output device ({0}); playing without sound")]
    NoDevice(String),
    #[error("the audio could not be played: {0}")]
    Play(String),
}

impl AudioOut<DefaultBackend> {
    /// Opens the default output device and loads `samples` (mono) paused at the start.
    pub fn new(samples: &[f32]) -> Result<Self, SoundError> {
        crate::media::quiet_sound_library();
        Self::with_settings(samples, AudioManagerSettings::default())
    }
}

impl<B: Backend> AudioOut<B> {
    /// Loads `samples` (mono, at the decoding rate) paused at the start on a backend.
    pub fn with_settings(
        samples: &[f32],
        settings: AudioManagerSettings<B>,
    ) -> Result<Self, SoundError>
    where
        B::Error: std::fmt::Debug,
    {
        let mut manager =
            AudioManager::<B>::new(settings).map_err(|e| SoundError::NoDevice(format!("{e:?}")))?;
        let frames: Arc<[kira::Frame]> = samples
            .iter()
            .map(|&s| kira::Frame { left: s, right: s })
            .collect();
        let data = StaticSoundData {
            sample_rate: AUDIO_RATE,
            frames,
            settings: StaticSoundSettings::new(),
            slice: None,
        };
        let mut handle = manager
            .play(data)
            .map_err(|e| SoundError::Play(e.to_string()))?;
        // Paused at once: the default tween would let a few milliseconds play.
        handle.pause(Tween {
            duration: std::time::Duration::ZERO,
            ..Default::default()
        });
        Ok(Self { manager, handle })
    }

    /// The backend (tests drive the mock backend's processing through it).
    pub fn backend_mut(&mut self) -> &mut B {
        self.manager.backend_mut()
    }
}

impl<B: Backend> SoundClock for AudioOut<B> {
    fn position_secs(&self) -> f64 {
        self.handle.position()
    }

    fn seek(&mut self, secs: f64) {
        self.handle.seek_to(secs);
    }

    fn set_playing(&mut self, playing: bool) {
        if playing {
            self.handle.resume(Tween::default());
        } else {
            self.handle.pause(Tween::default());
        }
    }

    fn set_rate(&mut self, rate: f64) {
        self.handle.set_playback_rate(rate, Tween::default());
    }
}

/// A stretch of time played on its own: once (stopping at its end) or over and over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlayRange {
    pub start_secs: f64,
    pub end_secs: f64,
    pub looping: bool,
}

/// Play state and the master clock.
pub struct Clock {
    position_secs: f64,
    pub playing: bool,
    pub speed: f64,
    pub duration_secs: f64,
    /// What is being played on its own (a segment), if anything.
    range: Option<PlayRange>,
    audio: Option<Box<dyn SoundClock>>,
}

impl Clock {
    pub fn new(duration_secs: f64) -> Self {
        Self {
            position_secs: 0.0,
            playing: false,
            speed: 1.0,
            duration_secs,
            range: None,
            audio: None,
        }
    }

    /// The stretch being played on its own, if any.
    pub fn range(&self) -> Option<PlayRange> {
        self.range
    }

    /// Plays `range` from its start: it stops at its end, or starts again when it loops.
    /// Seeking outside it or pausing ends it.
    pub fn play_range(&mut self, range: PlayRange) {
        let end = range.end_secs.min(self.duration_secs);
        if !(range.start_secs.is_finite() && end > range.start_secs) {
            return;
        }
        self.seek(range.start_secs);
        self.range = Some(PlayRange {
            end_secs: end,
            ..range
        });
        self.set_playing(true);
    }

    pub fn has_sound(&self) -> bool {
        self.audio.is_some()
    }

    /// Plays through `audio` from now on, at the current position and state.
    pub fn attach_audio(&mut self, mut audio: Box<dyn SoundClock>) {
        audio.seek(self.position_secs);
        audio.set_rate(self.speed);
        audio.set_playing(self.playing);
        self.audio = Some(audio);
    }

    /// Stops the sound and drops it (another track replaces it).
    pub fn detach_audio(&mut self) {
        if let Some(mut a) = self.audio.take() {
            a.set_playing(false);
        }
    }

    pub fn position_secs(&self) -> f64 {
        self.position_secs
    }

    /// Advances the clock by a frame of `dt` seconds (ignored while sound drives it).
    pub fn tick(&mut self, dt: f64) {
        if !self.playing {
            return;
        }
        match &self.audio {
            Some(a) => self.position_secs = a.position_secs(),
            None => self.position_secs += dt * self.speed,
        }
        if let Some(r) = self.range
            && self.position_secs >= r.end_secs
        {
            if r.looping {
                self.seek(r.start_secs);
            } else {
                self.position_secs = r.end_secs;
                if let Some(a) = &mut self.audio {
                    a.seek(r.end_secs);
                }
                self.set_playing(false);
            }
            return;
        }
        if self.position_secs >= self.duration_secs {
            self.position_secs = self.duration_secs;
            self.set_playing(false);
        }
    }

    pub fn seek(&mut self, t: f64) {
        let t = if t.is_finite() { t } else { 0.0 };
        self.position_secs = t.clamp(0.0, self.duration_secs.max(0.0));
        if let Some(r) = self.range
            && !(self.position_secs >= r.start_secs - 1e-9 && self.position_secs <= r.end_secs)
        {
            self.range = None;
        }
        if let Some(a) = &mut self.audio {
            a.seek(self.position_secs);
        }
    }

    pub fn set_playing(&mut self, playing: bool) {
        if playing && self.position_secs >= self.duration_secs {
            self.seek(0.0);
        }
        self.playing = playing;
        if !playing {
            self.range = None;
        }
        if let Some(a) = &mut self.audio {
            a.set_playing(playing);
        }
    }

    pub fn set_speed(&mut self, speed: f64) {
        self.speed = speed.clamp(SPEEDS[0], SPEEDS[SPEEDS.len() - 1]);
        if let Some(a) = &mut self.audio {
            a.set_rate(self.speed);
        }
    }

    /// The next speed up (`faster`) or down in [`SPEEDS`].
    pub fn step_speed(&mut self, faster: bool) {
        let i = SPEEDS
            .iter()
            .position(|&s| (s - self.speed).abs() < 1e-9)
            .unwrap_or(3);
        let j = if faster {
            (i + 1).min(SPEEDS.len() - 1)
        } else {
            i.saturating_sub(1)
        };
        self.set_speed(SPEEDS[j]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_follows_frame_time_at_its_speed_and_stops_at_the_end() {
        let mut c = Clock::new(2.0);
        c.tick(1.0);
        assert_eq!(c.position_secs(), 0.0, "paused");
        c.set_playing(true);
        c.set_speed(0.5);
        c.tick(1.0);
        assert!((c.position_secs() - 0.5).abs() < 1e-12);
        c.step_speed(true);
        c.step_speed(true);
        assert_eq!(c.speed, 1.0);
        c.tick(5.0);
        assert_eq!(c.position_secs(), 2.0);
        assert!(!c.playing);
        c.set_speed(9.0);
        assert_eq!(c.speed, 2.0);
    }

    /// Runs kira's mock backend for `blocks` blocks of 128 frames.
    fn process(out: &mut AudioOut<kira::backend::mock::MockBackend>, blocks: usize) {
        for _ in 0..blocks {
            out.backend_mut().on_start_processing();
            out.backend_mut().process();
        }
    }

    #[test]
    fn kira_plays_pauses_seeks_and_changes_rate_on_its_own_clock() {
        use kira::backend::mock::{MockBackend, MockBackendSettings};
        let samples = vec![0.1f32; AUDIO_RATE as usize * 10];
        let settings = AudioManagerSettings::<MockBackend> {
            backend_settings: MockBackendSettings {
                sample_rate: AUDIO_RATE,
            },
            ..Default::default()
        };
        let mut out = AudioOut::with_settings(&samples, settings).unwrap();
        process(&mut out, 10);
        assert!(
            out.position_secs() < 0.006,
            "loaded paused: {}",
            out.position_secs()
        );
        out.set_playing(true);
        // 1 s of output: 24000 frames in blocks of 128.
        process(&mut out, 188);
        let t = out.position_secs();
        assert!((t - 1.0).abs() < 0.02, "{t}");
        out.set_rate(2.0);
        process(&mut out, 94);
        let t2 = out.position_secs();
        assert!((t2 - t - 1.0).abs() < 0.02, "twice as fast: {t} -> {t2}");
        out.seek(5.0);
        // The position kira reports lags a block or two behind its commands.
        process(&mut out, 3);
        assert!(
            (out.position_secs() - 5.0).abs() < 0.05,
            "{}",
            out.position_secs()
        );
        out.set_playing(false);
        process(&mut out, 50);
        let paused = out.position_secs();
        process(&mut out, 50);
        assert_eq!(out.position_secs(), paused);
    }

    /// A sound clock that a test moves by hand.
    struct Fake(std::rc::Rc<std::cell::Cell<f64>>);

    impl SoundClock for Fake {
        fn position_secs(&self) -> f64 {
            self.0.get()
        }
        fn seek(&mut self, secs: f64) {
            self.0.set(secs);
        }
        fn set_playing(&mut self, _: bool) {}
        fn set_rate(&mut self, _: f64) {}
    }

    #[test]
    fn with_sound_the_clock_is_the_sound_position_not_the_frame_time() {
        let pos = std::rc::Rc::new(std::cell::Cell::new(0.0));
        let mut c = Clock::new(10.0);
        c.attach_audio(Box::new(Fake(pos.clone())));
        c.set_playing(true);
        pos.set(2.5);
        c.tick(0.016);
        assert_eq!(c.position_secs(), 2.5);
        c.seek(4.0);
        assert_eq!(pos.get(), 4.0, "seeking moves the sound");
    }

    #[test]
    fn a_range_plays_once_to_its_end_or_loops_until_paused() {
        let mut c = Clock::new(10.0);
        let once = PlayRange {
            start_secs: 2.0,
            end_secs: 3.0,
            looping: false,
        };
        c.play_range(once);
        assert!(c.playing);
        assert_eq!(c.position_secs(), 2.0);
        c.tick(0.6);
        c.tick(0.6);
        assert_eq!(c.position_secs(), 3.0, "stopped at the end");
        assert!(!c.playing);
        assert_eq!(c.range(), None);
        c.play_range(PlayRange {
            looping: true,
            ..once
        });
        c.tick(0.6);
        c.tick(0.6);
        assert_eq!(c.position_secs(), 2.0, "back to the start");
        assert!(c.playing && c.range().is_some());
        c.seek(7.0);
        assert_eq!(c.range(), None, "a seek outside ends the loop");
        c.play_range(PlayRange {
            start_secs: 4.0,
            end_secs: 4.0,
            looping: true,
        });
        assert_eq!(c.range(), None, "an empty range plays nothing");
    }

    #[test]
    fn typed_times_read_seconds_minutes_and_hours_and_what_the_studio_writes() {
        assert_eq!(parse_clock("83.5"), Ok(83.5));
        assert_eq!(parse_clock(" 83.5s "), Ok(83.5));
        assert_eq!(parse_clock("1:23.5"), Ok(83.5));
        assert_eq!(parse_clock("1:01:00"), Ok(3660.0));
        assert_eq!(parse_clock(&clock_text(83.25)), Ok(83.25));
        for bad in [
            "", "1:75", "-3", "a:10", "1::2", "nan", "inf", "1:61:00", "1:2:3:4",
        ] {
            assert!(parse_clock(bad).is_err(), "{bad}");
        }
        assert!(parse_clock("x1").unwrap_err().to_string().contains("`x1`"));
    }

    #[test]
    fn waveform_buckets_hold_min_and_max() {
        let w = waveform(&[0.1, -0.5, 0.3, 0.9, -0.2], 2);
        assert_eq!(w, vec![[-0.5, 0.1], [0.0, 0.9], [-0.2, 0.0]]);
    }
}
