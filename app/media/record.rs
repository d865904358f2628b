//! Recording a spoken instruction from an input device into a WAV file.
//!
//! A [`Microphone`] delivers mono samples to a [`Recorder`], whose writer thread writes them
//! as 16-bit PCM WAV and rewrites the header about four times a second. Whatever stops a
//! recording early (the device disappears, the disk fills up) leaves a playable file holding
//! everything up to the last header update, and the error says so.

use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// The rate asked of the device first: what the speech models read.
pub const PREFERRED_RATE_HZ: u32 = 16_000;

/// Why a recording could not start or did not finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordError {
    /// No input device at all.
    #[error(
        "no microphone: no audio input device was found (connect one, check that it is not muted and that the system lists it, e.g. `arecord -l`)"
    )]
    NoDevice,
    /// The device exists but would not open or stream.
    #[error("the microphone {device} cannot record: {message}")]
    Device { device: String, message: String },
    /// The output file could not be created.
    #[error("{}: cannot create the recording: {message}", path.display())]
    Create { path: PathBuf, message: String },
    /// Recording stopped early; what was recorded until then is in the file.
    #[error("{}: the recording stopped after {secs:.1} s: {message}; the {secs:.1} s recorded are kept in the file", path.display())]
    Interrupted {
        path: PathBuf,
        secs: f64,
        message: String,
    },
}

/// What a microphone sends to the recorder.
#[derive(Debug)]
pub enum InputEvent {
    /// Mono samples in [-1, 1].
    Samples(Vec<f32>),
    /// The device stopped delivering (unplugged, taken by another program).
    Lost(String),
}

/// A running input stream; dropping it stops the device.
pub trait ActiveInput {}

impl<T> ActiveInput for T {}

/// A source of mono samples: the default input device ([`SystemMicrophone`]) or a fake one.
pub trait Microphone {
    /// A name for messages.
    fn name(&self) -> String;

    /// Starts sending samples to `sink`; returns the stream (kept alive while recording) and
    /// the sample rate.
    fn start(
        &mut self,
        sink: Sender<InputEvent>,
    ) -> Result<(Box<dyn ActiveInput>, u32), RecordError>;
}

/// The system's default input device, through cpal.
#[derive(Debug, Default)]
pub struct SystemMicrophone;

impl Microphone for SystemMicrophone {
    fn name(&self) -> String {
        "the default input device".into()
    }

    fn start(
        &mut self,
        sink: Sender<InputEvent>,
    ) -> Result<(Box<dyn ActiveInput>, u32), RecordError> {
        use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
        super::quiet_sound_library();
        let host = cpal::default_host();
        let device = host.default_input_device().ok_or(RecordError::NoDevice)?;
        let name = device
            .description()
            .map(|d| d.to_string())
            .unwrap_or_else(|_| "(unnamed)".into());
        let fail = |message: String| RecordError::Device {
            device: name.clone(),
            message,
        };
        let supported = device
            .default_input_config()
            .map_err(|e| fail(e.to_string()))?;
        // 16 kHz when the device offers it at the default format, else the device's rate.
        let rate = device
            .supported_input_configs()
            .ok()
            .and_then(|mut configs| {
                configs.find(|c| {
                    c.sample_format() == supported.sample_format()
                        && c.channels() == supported.channels()
                        && c.min_sample_rate() <= PREFERRED_RATE_HZ
                        && PREFERRED_RATE_HZ <= c.max_sample_rate()
                })
            })
            .map_or(supported.sample_rate(), |_| PREFERRED_RATE_HZ);
        let mut config = supported.config();
        config.sample_rate = rate;
        let channels = usize::from(config.channels.max(1));
        let errors = sink.clone();
        let on_error = move |e: cpal::Error| {
            // Only a device that is gone ends the take; a dropped buffer (an overrun) does not.
            match e.kind() {
                cpal::ErrorKind::DeviceNotAvailable | cpal::ErrorKind::HostUnavailable => {
                    let _ = errors.send(InputEvent::Lost(e.to_string()));
                }
                _ => tracing::warn!("microphone: {e}"),
            }
        };
        macro_rules! build {
            ($t:ty) => {{
                let sink = sink.clone();
                device.build_input_stream::<$t, _, _>(
                    config,
                    move |data: &[$t], _| {
                        let mono = data
                            .chunks(channels)
                            .map(|frame| {
                                frame
                                    .iter()
                                    .map(|&s| <f32 as cpal::FromSample<$t>>::from_sample_(s))
                                    .sum::<f32>()
                                    / channels as f32
                            })
                            .collect();
                        let _ = sink.send(InputEvent::Samples(mono));
                    },
                    on_error,
                    None,
                )
            }};
        }
        let stream = match supported.sample_format() {
            cpal::SampleFormat::F32 => build!(f32),
            cpal::SampleFormat::I16 => build!(i16),
            cpal::SampleFormat::U16 => build!(u16),
            cpal::SampleFormat::I32 => build!(i32),
            other => return Err(fail(format!("its sample format {other} is not supported"))),
        }
        .map_err(|e| fail(e.to_string()))?;
        stream.play().map_err(|e| fail(e.to_string()))?;
        Ok((Box::new(stream), rate))
    }
}

/// A microphone for tests: sends its samples in chunks from a thread, then, if asked,
/// reports that the device was lost. `absent` makes it behave like a machine without one.
#[derive(Debug, Clone)]
pub struct FakeMicrophone {
    pub samples: Vec<f32>,
    pub rate: u32,
    pub chunk: usize,
    /// Report the device lost after sending the samples.
    pub lose_after: bool,
    pub absent: bool,
}

impl FakeMicrophone {
    /// A tone of `secs` seconds at `rate`.
    pub fn tone(secs: f64, rate: u32) -> Self {
        let n = (secs * f64::from(rate)) as usize;
        let samples = (0..n)
            .map(|i| 0.5 * (i as f32 * 440.0 * std::f32::consts::TAU / rate as f32).sin())
            .collect();
        Self {
            samples,
            rate,
            chunk: 1024,
            lose_after: false,
            absent: false,
        }
    }
}

impl Microphone for FakeMicrophone {
    fn name(&self) -> String {
        "the test microphone".into()
    }

    fn start(
        &mut self,
        sink: Sender<InputEvent>,
    ) -> Result<(Box<dyn ActiveInput>, u32), RecordError> {
        if self.absent {
            return Err(RecordError::NoDevice);
        }
        let samples = self.samples.clone();
        let chunk = self.chunk.max(1);
        let lose = self.lose_after;
        let thread = std::thread::Builder::new()
            .name("fake microphone".into())
            .spawn(move || {
                for c in samples.chunks(chunk) {
                    if sink.send(InputEvent::Samples(c.to_vec())).is_err() {
                        return;
                    }
                }
                if lose {
                    let _ = sink.send(InputEvent::Lost("the device was unplugged".into()));
                }
            })
            .map_err(|e| RecordError::Device {
                device: self.name(),
                message: e.to_string(),
            })?;
        Ok((Box::new(thread), self.rate))
    }
}

/// What the writer thread shares with the UI.
#[derive(Debug, Default)]
struct Shared {
    samples: AtomicU64,
    /// The peak of the last chunk, as f32 bits.
    peak: AtomicU32,
    error: Mutex<Option<String>>,
}

/// A finished recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Take {
    pub path: PathBuf,
    pub rate_hz: u32,
    pub samples: u64,
    /// Set when the recording stopped early; the file holds what came before.
    pub error: Option<RecordError>,
}

impl Take {
    pub fn duration_secs(&self) -> f64 {
        self.samples as f64 / f64::from(self.rate_hz.max(1))
    }
}

/// A recording in progress.
pub struct Recorder {
    path: PathBuf,
    rate_hz: u32,
    shared: Arc<Shared>,
    stream: Option<Box<dyn ActiveInput>>,
    stop: Sender<InputEvent>,
    writer: Option<JoinHandle<()>>,
}

impl Recorder {
    /// Starts recording from `mic` into a new WAV file at `path`.
    pub fn start(mic: &mut dyn Microphone, path: &Path) -> Result<Self, RecordError> {
        let (tx, rx) = channel();
        let (stream, rate_hz) = mic.start(tx.clone())?;
        // A new file: an existing recording is never written over.
        let file = File::create_new(path).map_err(|e| RecordError::Create {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::with_writer(BufWriter::new(file), path, rate_hz, stream, tx, rx)
    }

    /// Records into any seekable writer (tests simulate a full disk with one); `path` is
    /// what messages name.
    pub fn with_writer<W: Write + Seek + Send + 'static>(
        out: W,
        path: &Path,
        rate_hz: u32,
        stream: Box<dyn ActiveInput>,
        stop: Sender<InputEvent>,
        events: Receiver<InputEvent>,
    ) -> Result<Self, RecordError> {
        let spec = hound::WavSpec {
            channels: 1,
            sample_rate: rate_hz,
            bits_per_sample: 16,
            sample_format: hound::SampleFormat::Int,
        };
        let writer = hound::WavWriter::new(out, spec).map_err(|e| RecordError::Create {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let shared = Arc::new(Shared::default());
        let state = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name("record".into())
            .spawn(move || write_loop(writer, events, &state, rate_hz))
            .map_err(|e| RecordError::Create {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
        Ok(Self {
            path: path.to_path_buf(),
            rate_hz,
            shared,
            stream: Some(stream),
            stop,
            writer: Some(handle),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn rate_hz(&self) -> u32 {
        self.rate_hz
    }

    /// Seconds recorded so far.
    pub fn secs(&self) -> f64 {
        self.shared.samples.load(Ordering::Relaxed) as f64 / f64::from(self.rate_hz.max(1))
    }

    /// Samples written so far.
    pub fn samples(&self) -> u64 {
        self.shared.samples.load(Ordering::Relaxed)
    }

    /// The peak level of the latest samples, 0..1 (the level meter).
    pub fn level(&self) -> f32 {
        f32::from_bits(self.shared.peak.load(Ordering::Relaxed))
    }

    /// Why the recording stopped early, if it did (it keeps running until [`Self::stop`]).
    pub fn failure(&self) -> Option<RecordError> {
        let message = self.shared.error.lock().ok()?.clone()?;
        Some(RecordError::Interrupted {
            path: self.path.clone(),
            secs: self.secs(),
            message,
        })
    }

    /// Stops the device, finishes the file and returns the take.
    pub fn stop(mut self) -> Take {
        self.finish()
    }

    fn finish(&mut self) -> Take {
        self.stream = None;
        let _ = self.stop.send(InputEvent::Lost(STOP.into()));
        if let Some(h) = self.writer.take() {
            let _ = h.join();
        }
        Take {
            path: self.path.clone(),
            rate_hz: self.rate_hz,
            samples: self.samples(),
            error: self.failure(),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.writer.is_some() {
            self.finish();
        }
    }
}

/// The marker the recorder sends itself to stop the writer.
const STOP: &str = "\u{0}stop";

fn write_loop<W: Write + Seek>(
    mut writer: hound::WavWriter<W>,
    events: Receiver<InputEvent>,
    state: &Shared,
    rate_hz: u32,
) {
    let flush_every = u64::from(rate_hz / 4).max(1);
    let mut since_flush = 0u64;
    let mut failed = false;
    let fail = |message: String| {
        if let Ok(mut e) = state.error.lock() {
            e.get_or_insert(message);
        }
    };
    while let Ok(event) = events.recv() {
        match event {
            InputEvent::Samples(chunk) => {
                if failed {
                    continue;
                }
                let peak = chunk.iter().fold(0.0f32, |m, s| m.max(s.abs()));
                state.peak.store(peak.min(1.0).to_bits(), Ordering::Relaxed);
                let mut written = 0u64;
                for s in &chunk {
                    let v = (s.clamp(-1.0, 1.0) * f32::from(i16::MAX)).round() as i16;
                    if let Err(e) = writer.write_sample(v) {
                        fail(format!("cannot write: {e}"));
                        failed = true;
                        break;
                    }
                    written += 1;
                }
                since_flush += written;
                if !failed && since_flush >= flush_every {
                    since_flush = 0;
                    if let Err(e) = writer.flush() {
                        fail(format!("cannot write: {e}"));
                        failed = true;
                    }
                }
                if !failed {
                    // Counted once on disk (up to the next header update).
                    state.samples.fetch_add(written, Ordering::Relaxed);
                }
            }
            InputEvent::Lost(message) if message == STOP => break,
            InputEvent::Lost(message) => {
                fail(format!("the input device stopped ({message})"));
                failed = true;
            }
        }
    }
    if failed {
        // The header as of the last successful flush stays; rewriting it may still work
        // (it is at the start of the file) and then covers every whole sample written.
        let _ = writer.flush();
        return;
    }
    if let Err(e) = writer.finalize() {
        fail(format!("cannot finish the file: {e}"));
    }
}

/// A file name in `dir` that does not exist yet: `stem.wav`, `stem-2.wav`, ...
pub fn fresh_wav_path(dir: &Path, stem: &str) -> PathBuf {
    let first = dir.join(format!("{stem}.wav"));
    if !first.exists() {
        return first;
    }
    (2..)
        .map(|i| dir.join(format!("{stem}-{i}.wav")))
        .find(|p| !p.exists())
        .unwrap_or(first)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;
    use std::time::{Duration, Instant};

    fn wait_for(rec: &Recorder, samples: u64) {
        let start = Instant::now();
        while rec.samples() < samples && rec.failure().is_none() {
            assert!(start.elapsed() < Duration::from_secs(10), "timed out");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn a_take_is_a_16_bit_wav_with_every_sample() {
        let dir = tempfile::tempdir().unwrap();
        let path = fresh_wav_path(dir.path(), "narration");
        let mut mic = FakeMicrophone::tone(1.5, 16_000);
        let rec = Recorder::start(&mut mic, &path).unwrap();
        wait_for(&rec, 24_000);
        assert!(
            rec.level() > 0.4,
            "the meter shows the tone: {}",
            rec.level()
        );
        let take = rec.stop();
        assert_eq!(take.error, None);
        assert_eq!(take.samples, 24_000);
        assert!((take.duration_secs() - 1.5).abs() < 1e-9);
        let reader = hound::WavReader::open(&path).unwrap();
        assert_eq!(reader.spec().sample_rate, 16_000);
        assert_eq!(reader.spec().channels, 1);
        assert_eq!(reader.len(), 24_000);
        // The next take does not overwrite this one.
        assert_eq!(
            fresh_wav_path(dir.path(), "narration"),
            dir.path().join("narration-2.wav")
        );
    }

    #[test]
    fn a_device_lost_mid_recording_keeps_what_was_recorded() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("take.wav");
        let mut mic = FakeMicrophone::tone(1.0, 8_000);
        mic.lose_after = true;
        let rec = Recorder::start(&mut mic, &path).unwrap();
        let start = Instant::now();
        while rec.failure().is_none() {
            assert!(start.elapsed() < Duration::from_secs(10));
            std::thread::sleep(Duration::from_millis(5));
        }
        let take = rec.stop();
        let message = take.error.clone().unwrap().to_string();
        assert!(message.contains("unplugged"), "{message}");
        assert!(message.contains("take.wav"), "{message}");
        assert!(message.contains("are kept"), "{message}");
        assert_eq!(hound::WavReader::open(&path).unwrap().len(), 8_000);
    }

    #[test]
    fn no_microphone_is_a_message() {
        let mut mic = FakeMicrophone::tone(0.1, 8_000);
        mic.absent = true;
        let dir = tempfile::tempdir().unwrap();
        let err = Recorder::start(&mut mic, &dir.path().join("x.wav"))
            .err()
            .unwrap();
        assert_eq!(err, RecordError::NoDevice);
        assert!(err.to_string().contains("no microphone"));
        assert!(!dir.path().join("x.wav").exists(), "no empty file is left");
    }

    #[test]
    fn the_system_microphone_records_or_says_why_not() {
        // Machines without a sound card (CI) get an error, never a panic.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mic.wav");
        match Recorder::start(&mut SystemMicrophone, &path) {
            Ok(rec) => {
                let take = rec.stop();
                assert!(hound::WavReader::open(&take.path).is_ok());
            }
            Err(e) => assert!(
                matches!(e, RecordError::NoDevice | RecordError::Device { .. }),
                "{e}"
            ),
        }
    }

    /// A writer over shared bytes that fails once it holds `limit` bytes, like a full disk.
    #[derive(Clone)]
    struct FullDisk {
        bytes: Arc<Mutex<Cursor<Vec<u8>>>>,
        limit: u64,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            let mut c = self.bytes.lock().unwrap();
            let pos = c.position();
            let room = self.limit.saturating_sub(pos) as usize;
            // Overwriting bytes already there (the header) always works.
            let len = c.get_ref().len() as u64;
            let overwrite = len.saturating_sub(pos) as usize;
            let n = buf.len().min(room.max(overwrite));
            if n == 0 {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::StorageFull,
                    "No space left on device",
                ));
            }
            c.write(&buf[..n])
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Seek for FullDisk {
        fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
            self.bytes.lock().unwrap().seek(pos)
        }
    }

    #[test]
    fn a_full_disk_stops_the_recording_and_keeps_a_readable_file() {
        let disk = FullDisk {
            bytes: Arc::new(Mutex::new(Cursor::new(Vec::new()))),
            limit: 44 + 2 * 10_000,
        };
        let (tx, rx) = channel();
        let mut mic = FakeMicrophone::tone(2.0, 16_000);
        let (stream, rate) = mic.start(tx.clone()).unwrap();
        let rec = Recorder::with_writer(disk.clone(), Path::new("full.wav"), rate, stream, tx, rx)
            .unwrap();
        let start = Instant::now();
        while rec.failure().is_none() {
            assert!(start.elapsed() < Duration::from_secs(10));
            std::thread::sleep(Duration::from_millis(5));
        }
        let take = rec.stop();
        let message = take.error.unwrap().to_string();
        assert!(
            message.contains("full.wav") && message.contains("No space"),
            "{message}"
        );
        let bytes = disk.bytes.lock().unwrap().get_ref().clone();
        let reader = hound::WavReader::new(Cursor::new(bytes)).unwrap();
        assert!(
            reader.len() > 0 && reader.len() <= 10_000,
            "{}",
            reader.len()
        );
        assert!(take.samples <= 10_000);
    }
}
