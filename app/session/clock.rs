//! The clock the video, the sound and the timeline share, and the sound itself: decoded off
//! the UI thread, played through kira.
//!
//! When there is sound, kira's playback position is the master clock and video frames are
//! pulled for that time; without sound (no audio track, no device, tests) the clock advances
//! with the frame time it is given.

use std::path::PathBuf;

use kira::backend::Backend;
use kira::sound::streaming::{StreamingSoundData, StreamingSoundHandle};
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

/// The waveform of a sound, decoded off the UI thread without keeping the samples.
pub struct DecodedAudio {
    pub waveform: Vec<[f32; 2]>,
}

/// Drawing the waveform of a file, in the background; the envelope so far comes as it grows.
pub type AudioJob = Job<Result<DecodedAudio, MediaError>>;

/// How much sound between two updates of the waveform being drawn.
const WAVE_UPDATE_SECS: usize = 120;

/// Starts reading the audio of `path` (mono, at the playback rate) for its waveform. The
/// samples are not kept: an hour of sound is its envelope, about 1.4 MB.
pub fn decode_audio(path: PathBuf) -> AudioJob {
    Job::spawn(
        "audio decoding",
        move |h: &Handle<Result<DecodedAudio, MediaError>>| {
            let bucket = AUDIO_RATE as usize / WAVE_PER_SEC;
            let mut envelope = Envelope::new(bucket);
            let mut since_update = 0;
            let read = crate::media::audio_stream(&path, AUDIO_RATE, 1, &mut |piece| {
                if h.cancelled() {
                    return Err(MediaError::Argument("cancelled".into()));
                }
                envelope.push(piece);
                since_update += piece.len();
                if since_update >= WAVE_UPDATE_SECS * AUDIO_RATE as usize {
                    since_update = 0;
                    h.send(Ok(DecodedAudio {
                        waveform: envelope.buckets.clone(),
                    }));
                }
                Ok(())
            });
            h.send(read.map(|()| DecodedAudio {
                waveform: envelope.finish(),
            }));
        },
    )
}

/// The min and max of each bucket of samples, built as the samples come.
struct Envelope {
    bucket: usize,
    buckets: Vec<[f32; 2]>,
    /// The bucket being filled and how many samples it holds.
    open: [f32; 2],
    filled: usize,
}

impl Envelope {
    fn new(bucket: usize) -> Self {
        Self {
            bucket: bucket.max(1),
            buckets: Vec::new(),
            open: [0.0, 0.0],
            filled: 0,
        }
    }

    fn push(&mut self, samples: &[f32]) {
        for &s in samples {
            self.open = [self.open[0].min(s), self.open[1].max(s)];
            self.filled += 1;
            if self.filled == self.bucket {
                self.buckets.push(self.open);
                self.open = [0.0, 0.0];
                self.filled = 0;
            }
        }
    }

    fn finish(mut self) -> Vec<[f32; 2]> {
        if self.filled > 0 {
            self.buckets.push(self.open);
        }
        self.buckets
    }
}

/// The min and max of each bucket of `bucket` samples.
pub fn waveform(samples: &[f32], bucket: usize) -> Vec<[f32; 2]> {
    let mut e = Envelope::new(bucket);
    e.push(samples);
    e.finish()
}

/// The waveform buckets per second.
pub fn waveform_rate() -> f64 {
    WAVE_PER_SEC as f64
}

/// Frames a stretched block holds.
const STRETCH_BLOCK: usize = 2048;

/// A file's sound for kira, decoded on kira's own decoding thread as it plays, so that an
/// hour of sound is never in memory. At a speed other than 1 the sound is time-stretched
/// (Signalsmith Stretch) so that its pitch stays: frame `i` of the stream is the sound at
/// `i * speed / rate` seconds of the file.
pub struct FileDecoder {
    reader: crate::media::AudioReader,
    speed: f64,
    frames: usize,
    stretch: Option<signalsmith_stretch::Stretch>,
    /// Samples read from the file and not yet stretched.
    input: Vec<f32>,
    /// Stretched frames still to drop: the stretcher's output latency after a seek.
    discard: usize,
    ended: bool,
}

impl FileDecoder {
    /// The sound of `path` (`duration_secs` long) at `speed`, from the start.
    pub fn open(
        path: &std::path::Path,
        duration_secs: f64,
        speed: f64,
    ) -> Result<Self, MediaError> {
        let speed = speed.clamp(SPEEDS[0], SPEEDS[SPEEDS.len() - 1]);
        let reader = crate::media::AudioReader::open(path, AUDIO_RATE, 1)?;
        let stretch = ((speed - 1.0).abs() > 1e-9)
            .then(|| signalsmith_stretch::Stretch::preset_default(1, AUDIO_RATE));
        let mut d = Self {
            reader,
            speed,
            frames: (duration_secs.max(0.0) * f64::from(AUDIO_RATE) / speed).ceil() as usize,
            stretch,
            input: Vec::new(),
            discard: 0,
            ended: false,
        };
        d.restart(0.0)?;
        Ok(d)
    }

    /// The next samples of the file; silence past its end.
    fn read_into_input(&mut self, need: usize) -> Result<(), MediaError> {
        while self.input.len() < need && !self.ended {
            match self.reader.read()? {
                Some(piece) => self.input.extend_from_slice(&piece),
                None => self.ended = true,
            }
        }
        if self.input.len() < need {
            self.input.resize(need, 0.0);
        }
        Ok(())
    }

    /// Plays on from `t` seconds of the file. The stretcher is given the sound just before
    /// `t` and its latency is dropped, so the stream stays on the file's time.
    fn restart(&mut self, t: f64) -> Result<(), MediaError> {
        self.input.clear();
        self.ended = false;
        self.discard = 0;
        let rate = f64::from(AUDIO_RATE);
        match &mut self.stretch {
            None => self.reader.seek(t),
            Some(stretch) => {
                stretch.reset();
                let pre = stretch.input_latency();
                let from = (t - pre as f64 / rate).max(0.0);
                self.reader.seek(from)?;
                let preroll_len = ((t - from) * rate).round() as usize;
                self.read_into_input(preroll_len)?;
                let preroll: Vec<f32> = self.input.drain(..preroll_len).collect();
                let stretch = self.stretch.as_mut().expect("matched above");
                stretch.seek(&preroll, self.speed);
                self.discard = stretch.output_latency();
                Ok(())
            }
        }
    }

    /// The next block of samples (mono), never empty.
    fn next_block(&mut self) -> Result<Vec<f32>, MediaError> {
        if self.stretch.is_none() {
            return Ok(match self.reader.read()? {
                Some(piece) => piece,
                None => vec![0.0; STRETCH_BLOCK],
            });
        }
        loop {
            let need = (STRETCH_BLOCK as f64 * self.speed).round() as usize;
            self.read_into_input(need)?;
            let input: Vec<f32> = self.input.drain(..need).collect();
            let mut out = vec![0.0f32; STRETCH_BLOCK];
            if let Some(stretch) = &mut self.stretch {
                stretch.process(&input, &mut out);
            }
            let skip = self.discard.min(out.len());
            self.discard -= skip;
            if skip < out.len() {
                out.drain(..skip);
                return Ok(out);
            }
        }
    }
}

impl kira::sound::streaming::Decoder for FileDecoder {
    type Error = MediaError;

    fn sample_rate(&self) -> u32 {
        AUDIO_RATE
    }

    fn num_frames(&self) -> usize {
        self.frames
    }

    fn decode(&mut self) -> Result<Vec<kira::Frame>, MediaError> {
        Ok(self
            .next_block()?
            .into_iter()
            .map(|s| kira::Frame { left: s, right: s })
            .collect())
    }

    fn seek(&mut self, index: usize) -> Result<usize, MediaError> {
        self.restart(index as f64 * self.speed / f64::from(AUDIO_RATE))?;
        Ok(index)
    }
}

/// A sound whose playback position is the master clock.
pub trait SoundClock {
    /// Where playback is (seconds).
    fn position_secs(&self) -> f64;
    fn seek(&mut self, secs: f64);
    fn set_playing(&mut self, playing: bool);
    fn set_rate(&mut self, rate: f64);
    /// Why the sound stopped, once (a file that cannot be decoded further).
    fn take_error(&mut self) -> Option<String> {
        None
    }
}

/// Sound output through kira, on the default output device or any other backend: a file
/// streamed as it plays, at any speed with its pitch kept.
pub struct AudioOut<B: Backend = DefaultBackend> {
    manager: AudioManager<B>,
    handle: StreamingSoundHandle<MediaError>,
    path: PathBuf,
    duration_secs: f64,
    speed: f64,
    playing: bool,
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
    /// Opens the default output device and the sound of `path`, paused at the start.
    pub fn open(path: &std::path::Path, duration_secs: f64) -> Result<Self, SoundError> {
        crate::media::quiet_sound_library();
        // The device's own words (`The requested device is no longer available`), not the
        // error's debug form.
        let manager = AudioManager::<DefaultBackend>::new(AudioManagerSettings::default())
            .map_err(|e| SoundError::NoDevice(e.to_string()))?;
        Self::with_manager(manager, path, duration_secs)
    }
}

impl<B: Backend> AudioOut<B> {
    /// The sound of `path` (`duration_secs` long) on a backend, paused at the start.
    pub fn with_settings(
        path: &std::path::Path,
        duration_secs: f64,
        settings: AudioManagerSettings<B>,
    ) -> Result<Self, SoundError>
    where
        B::Error: std::fmt::Debug,
    {
        let manager =
            AudioManager::<B>::new(settings).map_err(|e| SoundError::NoDevice(format!("{e:?}")))?;
        Self::with_manager(manager, path, duration_secs)
    }

    fn with_manager(
        mut manager: AudioManager<B>,
        path: &std::path::Path,
        duration_secs: f64,
    ) -> Result<Self, SoundError> {
        let handle = Self::play(&mut manager, path, duration_secs, 1.0, 0.0)?;
        Ok(Self {
            manager,
            handle,
            path: path.to_path_buf(),
            duration_secs,
            speed: 1.0,
            playing: false,
        })
    }

    /// A paused stream of the file at `speed`, at `secs` of the file.
    fn play(
        manager: &mut AudioManager<B>,
        path: &std::path::Path,
        duration_secs: f64,
        speed: f64,
        secs: f64,
    ) -> Result<StreamingSoundHandle<MediaError>, SoundError> {
        let decoder = FileDecoder::open(path, duration_secs, speed)
            .map_err(|e| SoundError::Play(e.to_string()))?;
        let data = StreamingSoundData::from_decoder(decoder).start_position(secs / speed);
        let mut handle = manager
            .play(data)
            .map_err(|e| SoundError::Play(e.to_string()))?;
        // Paused at once: the default tween would let a few milliseconds play.
        handle.pause(Tween {
            duration: std::time::Duration::ZERO,
            ..Default::default()
        });
        Ok(handle)
    }

    /// The backend (tests drive the mock backend's processing through it).
    pub fn backend_mut(&mut self) -> &mut B {
        self.manager.backend_mut()
    }
}

impl<B: Backend> SoundClock for AudioOut<B> {
    fn position_secs(&self) -> f64 {
        self.handle.position() * self.speed
    }

    /// Paused, kira drops what it had decoded ahead and seeks; playing, it would first play
    /// out what it holds (16384 frames, 0.7 s), so the stream starts anew at `secs`.
    fn seek(&mut self, secs: f64) {
        if self.playing {
            self.restart(secs, self.speed);
        } else {
            self.handle.seek_to(secs / self.speed);
        }
    }

    fn set_playing(&mut self, playing: bool) {
        self.playing = playing;
        if playing {
            self.handle.resume(Tween::default());
        } else {
            self.handle.pause(Tween::default());
        }
    }

    fn take_error(&mut self) -> Option<String> {
        self.handle.pop_error().map(|e| e.to_string())
    }

    /// A new speed is a new stream (the stretch is set when it starts), from where the
    /// sound is now.
    fn set_rate(&mut self, rate: f64) {
        if (rate - self.speed).abs() < 1e-9 {
            return;
        }
        let at = self.position_secs();
        self.restart(at, rate);
    }
}

impl<B: Backend> AudioOut<B> {
    /// Replaces the stream with one at `speed` from `secs` of the file, playing if the
    /// sound was.
    fn restart(&mut self, secs: f64, speed: f64) {
        match Self::play(
            &mut self.manager,
            &self.path,
            self.duration_secs,
            speed,
            secs,
        ) {
            Ok(handle) => {
                self.handle.stop(Tween {
                    duration: std::time::Duration::ZERO,
                    ..Default::default()
                });
                self.handle = handle;
                self.speed = speed;
                if self.playing {
                    self.handle.resume(Tween::default());
                }
            }
            Err(e) => tracing::warn!("the sound could not start at {secs:.2} s: {e}"),
        }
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

    /// Why the sound stopped, if it did since the last call; it is dropped then, and the
    /// clock goes on with the frame time.
    pub fn take_sound_error(&mut self) -> Option<String> {
        let e = self.audio.as_mut()?.take_error()?;
        self.audio = None;
        Some(e)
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

    /// A mono WAV at the playback rate holding `f(t)` for `secs`.
    fn wav(dir: &std::path::Path, secs: f64, f: impl Fn(f64) -> f32) -> PathBuf {
        let path = dir.join("sound.wav");
        let spec = hound::WavSpec {
            channels: 1,
            sample_rate: AUDIO_RATE,
            bits_per_sample: 32,
            sample_format: hound::SampleFormat::Float,
        };
        let mut w = hound::WavWriter::create(&path, spec).unwrap();
        for i in 0..(secs * f64::from(AUDIO_RATE)) as usize {
            w.write_sample(f(i as f64 / f64::from(AUDIO_RATE))).unwrap();
        }
        w.finalize().unwrap();
        path
    }

    /// `secs` of output from the decoder, after its first `skip_secs`.
    fn decoded(d: &mut FileDecoder, skip_secs: f64, secs: f64) -> Vec<f32> {
        use kira::sound::streaming::Decoder;
        let rate = f64::from(AUDIO_RATE);
        let mut out = Vec::new();
        while (out.len() as f64) < (skip_secs + secs) * rate {
            out.extend(d.decode().unwrap().into_iter().map(|f| f.left));
        }
        out[(skip_secs * rate) as usize..((skip_secs + secs) * rate) as usize].to_vec()
    }

    /// The frequency of a tone by its zero crossings.
    fn frequency(samples: &[f32]) -> f64 {
        let crossings = samples
            .windows(2)
            .filter(|w| (w[0] < 0.0) != (w[1] < 0.0))
            .count();
        crossings as f64 / 2.0 / (samples.len() as f64 / f64::from(AUDIO_RATE))
    }

    #[test]
    fn a_file_streams_at_any_speed_with_its_pitch_and_seeks_to_the_sample() {
        let dir = tempfile::tempdir().unwrap();
        let tone = wav(dir.path(), 4.0, |t| {
            0.5 * (2.0 * std::f64::consts::PI * 440.0 * t).sin() as f32
        });
        for speed in [0.5, 1.0, 2.0] {
            let mut d = FileDecoder::open(&tone, 4.0, speed).unwrap();
            assert_eq!(
                kira::sound::streaming::Decoder::num_frames(&d),
                (4.0 * f64::from(AUDIO_RATE) / speed) as usize
            );
            let f = frequency(&decoded(&mut d, 0.2, 1.0));
            assert!((f - 440.0).abs() < 440.0 * 0.02, "{speed}x: {f} Hz");
        }
        // A ramp tells where the stream is: a seek lands on its sample.
        let ramp = wav(dir.path(), 3.0, |t| (t / 3.0) as f32);
        let mut d = FileDecoder::open(&ramp, 3.0, 1.0).unwrap();
        let at = kira::sound::streaming::Decoder::seek(&mut d, 36_000).unwrap();
        assert_eq!(at, 36_000);
        let first = decoded(&mut d, 0.0, 0.01)[0];
        assert!((first - 0.5).abs() < 0.002, "{first}");
        // Past the end there is silence, never an empty block.
        kira::sound::streaming::Decoder::seek(&mut d, 100_000).unwrap();
        assert!(decoded(&mut d, 0.0, 0.5).iter().all(|&v| v == 0.0));
        // A file without sound cannot be streamed: the error names it.
        let none = dir.path().join("none.wav");
        std::fs::write(&none, b"RIFF").unwrap();
        let e = FileDecoder::open(&none, 1.0, 1.0).err().unwrap();
        assert!(e.to_string().contains("none.wav"), "{e}");
    }

    /// Runs kira's mock backend for `blocks` blocks of 128 frames, giving its decoding
    /// thread time to keep up.
    fn process(out: &mut AudioOut<kira::backend::mock::MockBackend>, blocks: usize) {
        for _ in 0..blocks {
            std::thread::sleep(std::time::Duration::from_micros(300));
            out.backend_mut().on_start_processing();
            out.backend_mut().process();
        }
    }

    /// Processes blocks until the position is within 0.05 s of `target` (kira's streams take
    /// the seek on their decoding thread, which a busy machine runs late), for at most 3 s;
    /// the position then.
    fn settle_at(out: &mut AudioOut<kira::backend::mock::MockBackend>, target: f64) -> f64 {
        let started = std::time::Instant::now();
        loop {
            std::thread::sleep(std::time::Duration::from_millis(10));
            process(out, 1);
            let t = out.position_secs();
            // Generous: kira's decoder thread refills after a seek, and a loaded machine
            // (the whole test suite at once) can keep it waiting for seconds.
            if (t - target).abs() < 0.05 || started.elapsed().as_secs_f64() > 20.0 {
                return t;
            }
        }
    }

    #[test]
    fn kira_streams_pauses_seeks_and_changes_speed_on_its_own_clock() {
        use kira::backend::mock::{MockBackend, MockBackendSettings};
        let dir = tempfile::tempdir().unwrap();
        let tone = wav(dir.path(), 10.0, |t| {
            0.3 * (2.0 * std::f64::consts::PI * 220.0 * t).sin() as f32
        });
        let settings = AudioManagerSettings::<MockBackend> {
            backend_settings: MockBackendSettings {
                sample_rate: AUDIO_RATE,
            },
            ..Default::default()
        };
        let mut out = AudioOut::with_settings(&tone, 10.0, settings).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(50));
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
        assert!((t - 1.0).abs() < 0.03, "{t}");
        // Twice the speed: a new stream from the same place, the position in the file's time.
        out.set_rate(2.0);
        std::thread::sleep(std::time::Duration::from_millis(50));
        process(&mut out, 2);
        let t1 = out.position_secs();
        assert!(
            (t1 - t).abs() < 0.05,
            "the speed change keeps the place: {t} -> {t1}"
        );
        process(&mut out, 94);
        let t2 = out.position_secs();
        assert!((t2 - t1 - 1.0).abs() < 0.05, "twice as fast: {t1} -> {t2}");
        out.seek(5.0);
        let at = settle_at(&mut out, 5.0);
        assert!((at - 5.0).abs() < 0.05, "{at}");
        out.set_playing(false);
        process(&mut out, 50);
        let paused = out.position_secs();
        process(&mut out, 50);
        assert_eq!(out.position_secs(), paused);
        assert_eq!(out.take_error(), None);
        // Paused, a seek (scrubbing) moves the same stream.
        out.seek(2.0);
        let at = settle_at(&mut out, 2.0);
        assert!((at - 2.0).abs() < 0.05, "{at}");
    }

    #[test]
    fn a_sound_that_cannot_be_decoded_further_says_why() {
        use kira::backend::mock::{MockBackend, MockBackendSettings};
        let dir = tempfile::tempdir().unwrap();
        // Half a second of sound, then samples that are not numbers.
        let broken = wav(dir.path(), 2.0, |t| if t < 0.5 { 0.1 } else { f32::NAN });
        let settings = AudioManagerSettings::<MockBackend> {
            backend_settings: MockBackendSettings {
                sample_rate: AUDIO_RATE,
            },
            ..Default::default()
        };
        let mut out = AudioOut::with_settings(&broken, 2.0, settings).unwrap();
        out.set_playing(true);
        let mut error = None;
        for _ in 0..200 {
            process(&mut out, 10);
            error = out.take_error();
            if error.is_some() {
                break;
            }
        }
        let error = error.expect("the decoding error comes back");
        assert!(
            error.contains("not finite") && error.contains("sound.wav"),
            "{error}"
        );
        // The clock hands the reason on once and goes on without the sound.
        struct Broken(Option<String>);
        impl SoundClock for Broken {
            fn position_secs(&self) -> f64 {
                0.0
            }
            fn seek(&mut self, _: f64) {}
            fn set_playing(&mut self, _: bool) {}
            fn set_rate(&mut self, _: f64) {}
            fn take_error(&mut self) -> Option<String> {
                self.0.take()
            }
        }
        let mut clock = Clock::new(2.0);
        clock.attach_audio(Box::new(Broken(Some(error))));
        assert!(
            clock
                .take_sound_error()
                .is_some_and(|e| e.contains("not finite"))
        );
        assert!(!clock.has_sound());
        assert_eq!(clock.take_sound_error(), None);
        clock.set_playing(true);
        clock.tick(0.5);
        assert_eq!(clock.position_secs(), 0.5, "on the frame time");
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
    fn waveform_buckets_hold_min_and_max_however_the_samples_come() {
        let w = waveform(&[0.1, -0.5, 0.3, 0.9, -0.2], 2);
        assert_eq!(w, vec![[-0.5, 0.1], [0.0, 0.9], [-0.2, 0.0]]);
        let mut e = Envelope::new(2);
        e.push(&[0.1]);
        e.push(&[-0.5, 0.3]);
        e.push(&[0.9, -0.2]);
        assert_eq!(e.finish(), w);
    }
}
