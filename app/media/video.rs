//! Video and audio files decoded through FFmpeg's libraries (ffmpeg-next against the system's
//! FFmpeg, Debian's 5.1): every container and codec FFmpeg reads, frame-exact timestamps,
//! swscale for RGB and swresample for PCM, in-process (no pipe to a child process per frame).

use std::path::{Path, PathBuf};
use std::sync::Once;

use ffmpeg::format::{Pixel, Sample, sample};
use ffmpeg::media::Type;
use ffmpeg::software::{resampling, scaling};
use ffmpeg::util::channel_layout::ChannelLayout;
use ffmpeg_next as ffmpeg;
use serde::Serialize;

/// A media file that cannot be read as asked.
#[derive(Debug, thiserror::Error)]
pub enum MediaError {
    #[error("{}: cannot open as a media file: {message}", path.display())]
    Open { path: PathBuf, message: String },
    #[error("{}: has no video stream", path.display())]
    NoVideo { path: PathBuf },
    #[error("{}: a still image ({format}), not a video", path.display())]
    Still { path: PathBuf, format: String },
    #[error("{}: has no audio stream", path.display())]
    NoAudio { path: PathBuf },
    #[error("{}: {message}", path.display())]
    Decode { path: PathBuf, message: String },
    #[error("{0}")]
    Argument(String),
}

/// The audio stream of a file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AudioInfo {
    pub sample_rate: u32,
    pub channels: u16,
    pub codec: String,
}

/// What `sous media probe` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Probe {
    pub duration_secs: f64,
    pub width: u32,
    pub height: u32,
    /// The average frame rate (a variable-rate video's mean).
    pub fps: f64,
    pub frames: u64,
    pub video_codec: String,
    pub audio: Option<AudioInfo>,
}

/// A decoded video frame as RGB, with its presentation time.
#[derive(Debug, Clone)]
pub struct Frame {
    pub time_secs: f64,
    pub image: image::RgbImage,
}

fn init() {
    static INIT: Once = Once::new();
    INIT.call_once(|| {
        let _ = ffmpeg::init();
        // Errors come back as values; FFmpeg's own log would repeat them on stderr.
        ffmpeg::log::set_level(ffmpeg::log::Level::Quiet);
    });
}

fn open(path: &Path) -> Result<ffmpeg::format::context::Input, MediaError> {
    init();
    // FFmpeg opens the path itself: a pipe or device is refused before it could block.
    if let Err(e) = crate::fsutil::check_input(path, crate::limits::MEDIA) {
        return Err(MediaError::Open {
            path: path.to_path_buf(),
            message: e.source.to_string(),
        });
    }
    let refuse = |message: String| MediaError::Open {
        path: path.to_path_buf(),
        message,
    };
    // Playlists and session descriptions make FFmpeg open other files or the network (an
    // HLS playlist's segments, a concat list's entries, an SDP's streams): a lesson's "video"
    // could name any file through one. They are refused before FFmpeg sees them.
    let head = crate::fsutil::read_head(path, 512, crate::limits::MEDIA)
        .map_err(|e| refuse(e.source.to_string()))?;
    let text = String::from_utf8_lossy(&head);
    let text = text.trim_start_matches('\u{feff}').trim_start();
    if let Some(kind) = [
        ("#EXTM3U", "an HLS or M3U playlist"),
        ("ffconcat", "an FFmpeg concat list"),
        ("v=0", "an SDP session description"),
    ]
    .iter()
    .find_map(|(start, kind)| text.starts_with(start).then_some(kind))
    .or_else(|| text.contains("<MPD").then_some(&"a DASH manifest"))
    {
        return Err(refuse(format!(
            "{kind}, which names other files or streams; sous reads only plain video and audio files"
        )));
    }
    let mut options = ffmpeg::Dictionary::new();
    // Only local files, whatever the container asks for.
    options.set("protocol_whitelist", "file");
    let input =
        ffmpeg::format::input_with_dictionary(path, options).map_err(|e| refuse(e.to_string()))?;
    let demuxer = input.format().name().to_string();
    if ["hls", "concat", "dash", "sdp", "rtsp", "rtp"].contains(&demuxer.as_str()) {
        return Err(refuse(format!(
            "read by FFmpeg's {demuxer} demuxer, which opens other files or streams; sous reads only plain video and audio files"
        )));
    }
    Ok(input)
}

fn decode_error(path: &Path) -> impl Fn(ffmpeg::Error) -> MediaError + '_ {
    move |e| MediaError::Decode {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The best stream of `kind` in the file at `path`: the open input, the stream's index and
/// time base, and a decoder for it; None when the file has no such stream.
fn open_stream(
    path: &Path,
    kind: Type,
) -> Result<
    Option<(
        ffmpeg::format::context::Input,
        usize,
        ffmpeg::Rational,
        ffmpeg::decoder::Decoder,
    )>,
    MediaError,
> {
    let input = open(path)?;
    let Some(stream) = input.streams().best(kind) else {
        return Ok(None);
    };
    let (index, base) = (stream.index(), stream.time_base());
    let decoder = ffmpeg::codec::context::Context::from_parameters(stream.parameters())
        .map_err(decode_error(path))?
        .decoder();
    Ok(Some((input, index, base, decoder)))
}

/// Moves `input` to the packet at or before `t` seconds (the start when there is none).
fn seek_input(
    input: &mut ffmpeg::format::context::Input,
    t: f64,
    path: &Path,
) -> Result<(), MediaError> {
    let target = (t.max(0.0) * f64::from(ffmpeg::ffi::AV_TIME_BASE)) as i64;
    if input.seek(target, ..target).is_err() {
        input.seek(0, ..1).map_err(decode_error(path))?;
    }
    Ok(())
}

fn seconds(ts: i64, base: ffmpeg::Rational) -> f64 {
    ts as f64 * f64::from(base)
}

/// Reads a file's streams: size, rate, frame count, codecs, audio.
pub fn probe(path: &Path) -> Result<Probe, MediaError> {
    let mut input = open(path)?;
    let fail = decode_error(path);
    // FFmpeg reads a PNG or JPEG (whatever it is named) as a one-picture stream.
    let format = input.format().name().to_string();
    if format == "image2" || format.ends_with("_pipe") {
        return Err(MediaError::Still {
            path: path.to_path_buf(),
            format,
        });
    }
    let (index, width, height, fps, codec, mut frames) = {
        let stream = input
            .streams()
            .best(Type::Video)
            .ok_or_else(|| MediaError::NoVideo {
                path: path.to_path_buf(),
            })?;
        let context =
            ffmpeg::codec::context::Context::from_parameters(stream.parameters()).map_err(&fail)?;
        let decoder = context.decoder().video().map_err(&fail)?;
        let rate = stream.avg_frame_rate();
        let fps = if rate.denominator() != 0 {
            f64::from(rate)
        } else {
            0.0
        };
        let codec = decoder.codec().map_or_else(
            || format!("{:?}", stream.parameters().id()),
            |c| c.name().to_string(),
        );
        (
            stream.index(),
            decoder.width(),
            decoder.height(),
            fps,
            codec,
            stream.frames().max(0) as u64,
        )
    };
    let audio = match input.streams().best(Type::Audio) {
        Some(stream) => {
            let context = ffmpeg::codec::context::Context::from_parameters(stream.parameters())
                .map_err(&fail)?;
            let decoder = context.decoder().audio().map_err(&fail)?;
            Some(AudioInfo {
                sample_rate: decoder.rate(),
                channels: decoder.channels(),
                codec: decoder.codec().map_or_else(
                    || format!("{:?}", stream.parameters().id()),
                    |c| c.name().to_string(),
                ),
            })
        }
        None => None,
    };
    if frames == 0 {
        // Containers without a frame count (WebM, some AVIs): count the video packets.
        frames = input.packets().filter(|(s, _)| s.index() == index).count() as u64;
    }
    let duration_secs = if input.duration() > 0 {
        input.duration() as f64 / f64::from(ffmpeg::ffi::AV_TIME_BASE)
    } else {
        0.0
    };
    if width == 0 || height == 0 {
        return Err(MediaError::Decode {
            path: path.to_path_buf(),
            message: format!("the video stream has no picture size ({width}x{height})"),
        });
    }
    let max_side = crate::limits::IMAGE_PIXELS;
    if width > max_side || height > max_side {
        return Err(MediaError::Decode {
            path: path.to_path_buf(),
            message: format!(
                "the video's pictures are {width}x{height}, more than {max_side} on a side"
            ),
        });
    }
    let duration_secs = declared_duration(path, duration_secs)?;
    // A day at 240 frames a second: a frame count past it is a damaged header.
    if frames as f64 > crate::limits::MEDIA_SECS * 240.0 {
        return Err(MediaError::Decode {
            path: path.to_path_buf(),
            message: format!(
                "the video says it has {frames} frames, more than a day's at 240 frames a second: a damaged header?"
            ),
        });
    }
    Ok(Probe {
        duration_secs,
        width,
        height,
        fps,
        frames,
        video_codec: codec,
        audio,
    })
}

/// Sequential decoding of a file's video stream, frame by frame in presentation order, with
/// seeking. Damaged packets are skipped; the work per frame is bounded by the file's size.
pub struct VideoReader {
    path: PathBuf,
    input: ffmpeg::format::context::Input,
    index: usize,
    base: ffmpeg::Rational,
    decoder: ffmpeg::decoder::Video,
    /// Scalers by (input format, input size, output size): sampling may ask for two sizes.
    scalers: Vec<(ScalerKey, scaling::Context)>,
    eof: bool,
}

type ScalerKey = (Pixel, u32, u32, u32, u32);

impl VideoReader {
    /// Opens the best video stream of a file.
    pub fn open(path: &Path) -> Result<Self, MediaError> {
        let (input, index, base, decoder) =
            open_stream(path, Type::Video)?.ok_or_else(|| MediaError::NoVideo {
                path: path.to_path_buf(),
            })?;
        let decoder = decoder.video().map_err(decode_error(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            input,
            index,
            base,
            decoder,
            scalers: Vec::new(),
            eof: false,
        })
    }

    /// Moves to the key frame at or before `t` (the start when there is none); the next
    /// frames decoded follow from there.
    pub fn seek(&mut self, t: f64) -> Result<(), MediaError> {
        seek_input(&mut self.input, t, &self.path)?;
        self.decoder.flush();
        self.eof = false;
        Ok(())
    }

    /// The next decoded frame (in FFmpeg's pixel format) and its time, or `None` at the end.
    fn next_raw(&mut self) -> Option<(f64, ffmpeg::frame::Video)> {
        let mut decoded = ffmpeg::frame::Video::empty();
        loop {
            if self.decoder.receive_frame(&mut decoded).is_ok() {
                let pts = decoded.timestamp().or(decoded.pts()).unwrap_or(0);
                return Some((seconds(pts, self.base), decoded));
            }
            if self.eof {
                return None;
            }
            match self.input.packets().next() {
                Some((stream, packet)) => {
                    // A damaged packet is skipped: the decoder resumes at what it can use.
                    if stream.index() == self.index {
                        let _ = self.decoder.send_packet(&packet);
                    }
                }
                None => {
                    let _ = self.decoder.send_eof();
                    self.eof = true;
                }
            }
        }
    }

    /// The next frame as RGB, or `None` at the end of the stream.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, MediaError> {
        match self.next_raw() {
            Some((time_secs, raw)) => Ok(Some(Frame {
                time_secs,
                image: self.convert_rgb(&raw, None)?,
            })),
            None => Ok(None),
        }
    }

    /// The frame shown at `t`: the last frame whose presentation time is at or before `t`
    /// (the first frame for a time before it, the last one for a time after the end).
    pub fn frame_at(&mut self, t: f64) -> Result<Frame, MediaError> {
        self.frame_at_and_next(t).map(|(shown, _)| shown)
    }

    /// The frame shown at `t` (see [`Self::frame_at`]) and the one after it, which finding
    /// it decoded (None at the end): playing on from `t` loses no frame.
    pub fn frame_at_and_next(&mut self, t: f64) -> Result<(Frame, Option<Frame>), MediaError> {
        if !t.is_finite() || t < 0.0 {
            return Err(MediaError::Argument(format!(
                "the time must be a number of seconds >= 0, got {t}"
            )));
        }
        self.seek(t)?;
        let mut shown: Option<(f64, ffmpeg::frame::Video)> = None;
        let mut next = None;
        while let Some((time, raw)) = self.next_raw() {
            if time > t + 1e-9 && shown.is_some() {
                next = Some((time, raw));
                break;
            }
            let past = time > t + 1e-9;
            shown = Some((time, raw));
            if past {
                break;
            }
        }
        let (time_secs, raw) = shown.ok_or_else(|| MediaError::Decode {
            path: self.path.clone(),
            message: "no video frame could be decoded".into(),
        })?;
        let shown = Frame {
            time_secs,
            image: self.convert_rgb(&raw, None)?,
        };
        let next = match next {
            Some((time_secs, raw)) => Some(Frame {
                time_secs,
                image: self.convert_rgb(&raw, None)?,
            }),
            None => None,
        };
        Ok((shown, next))
    }

    /// Decodes the stream once, from where the reader stands, and hands `visit` the frame
    /// shown at each of `times` (ascending; see [`Self::frame_at`]) as one RGB image per
    /// entry of `sizes` (`None`: the stored size). Only the frames asked for are converted.
    pub fn sample<E: From<MediaError>>(
        &mut self,
        times: &[f64],
        sizes: &[Option<(u32, u32)>],
        mut visit: impl FnMut(usize, Vec<image::RgbImage>) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut current: Option<(f64, ffmpeg::frame::Video)> = None;
        let mut pending = self.next_raw();
        for (i, &t) in times.iter().enumerate() {
            while let Some((time, _)) = &pending {
                if *time <= t + 1e-9 || current.is_none() {
                    current = pending.take();
                    pending = self.next_raw();
                } else {
                    break;
                }
            }
            let Some((_, raw)) = &current else {
                return Err(MediaError::Decode {
                    path: self.path.clone(),
                    message: "no video frame could be decoded".into(),
                }
                .into());
            };
            let images = sizes
                .iter()
                .map(|&size| self.convert_rgb(raw, size))
                .collect::<Result<Vec<_>, _>>()?;
            visit(i, images)?;
        }
        Ok(())
    }

    fn convert_rgb(
        &mut self,
        frame: &ffmpeg::frame::Video,
        size: Option<(u32, u32)>,
    ) -> Result<image::RgbImage, MediaError> {
        let fail = decode_error(&self.path);
        let (w, h) = (frame.width(), frame.height());
        let (out_w, out_h) = size.unwrap_or((w, h));
        let key = (frame.format(), w, h, out_w, out_h);
        let slot = match self.scalers.iter().position(|(k, _)| *k == key) {
            Some(slot) => slot,
            None => {
                let context = scaling::Context::get(
                    frame.format(),
                    w,
                    h,
                    Pixel::RGB24,
                    out_w,
                    out_h,
                    scaling::Flags::BILINEAR,
                )
                .map_err(&fail)?;
                // A stream that changes size mid-way keeps the list short.
                if self.scalers.len() >= 4 {
                    self.scalers.remove(0);
                }
                self.scalers.push((key, context));
                self.scalers.len() - 1
            }
        };
        let scaler = &mut self.scalers[slot].1;
        let mut rgb = ffmpeg::frame::Video::empty();
        scaler.run(frame, &mut rgb).map_err(&fail)?;
        let (w, h) = (rgb.width() as usize, rgb.height() as usize);
        let stride = rgb.stride(0);
        let data = rgb.data(0);
        let mut out = Vec::with_capacity(w * h * 3);
        for row in 0..h {
            out.extend_from_slice(&data[row * stride..row * stride + 3 * w]);
        }
        image::RgbImage::from_raw(w as u32, h as u32, out).ok_or_else(|| MediaError::Decode {
            path: self.path.clone(),
            message: "a decoded frame has the wrong size".into(),
        })
    }
}

/// The frame shown at `t` in a file (see [`VideoReader::frame_at`]).
pub fn frame_at(path: &Path, t: f64) -> Result<Frame, MediaError> {
    VideoReader::open(path)?.frame_at(t)
}

/// A duration a file declares, refused past [`crate::limits::MEDIA_SECS`]: work and memory
/// are sized by it (features, the waveform, the timeline), so a damaged header claiming
/// 136 years must stop here rather than in an allocation.
fn declared_duration(path: &Path, secs: f64) -> Result<f64, MediaError> {
    let max = crate::limits::MEDIA_SECS;
    if !secs.is_finite() || secs > max {
        return Err(MediaError::Decode {
            path: path.to_path_buf(),
            message: format!(
                "the file says it lasts {secs:.0} s, more than a video or audio file may ({max} s, a day): a damaged header?"
            ),
        });
    }
    Ok(secs.max(0.0))
}

/// The length of a file's audio track in seconds (0 when the container does not say), or
/// [`MediaError::NoAudio`]. Audio-only files are fine.
pub fn audio_duration(path: &Path) -> Result<f64, MediaError> {
    let input = open(path)?;
    let stream = input
        .streams()
        .best(Type::Audio)
        .ok_or_else(|| MediaError::NoAudio {
            path: path.to_path_buf(),
        })?;
    let own = stream.duration() as f64 * f64::from(stream.time_base());
    let secs = if input.duration() > 0 {
        input.duration() as f64 / f64::from(ffmpeg::ffi::AV_TIME_BASE)
    } else if own > 0.0 {
        own
    } else {
        0.0
    };
    declared_duration(path, secs)
}

/// The whole audio track as interleaved f32 PCM at `rate` with `channels` (1 or 2).
pub fn audio(path: &Path, rate: u32, channels: u16) -> Result<Vec<f32>, MediaError> {
    let mut out = Vec::new();
    audio_stream(path, rate, channels, &mut |chunk| {
        out.extend_from_slice(chunk);
        Ok(())
    })?;
    Ok(out)
}

/// The audio track as it is decoded, in pieces of interleaved f32 PCM at `rate` with
/// `channels` (1 or 2), each given to `sink` (an error from it stops the decoding): the
/// memory used does not grow with the file's length.
pub fn audio_stream(
    path: &Path,
    rate: u32,
    channels: u16,
    sink: &mut dyn FnMut(&[f32]) -> Result<(), MediaError>,
) -> Result<(), MediaError> {
    let mut reader = AudioReader::open(path, rate, channels)?;
    while let Some(piece) = reader.read()? {
        sink(&piece)?;
    }
    Ok(())
}

/// A file's audio track decoded on demand, in pieces of interleaved f32 PCM at a chosen
/// rate and channel count, with seeking: what plays a long file without holding it.
pub struct AudioReader {
    path: PathBuf,
    input: ffmpeg::format::context::Input,
    index: usize,
    base: ffmpeg::Rational,
    decoder: ffmpeg::decoder::Audio,
    resampler: Option<resampling::Context>,
    rate: u32,
    channels: u16,
    layout: ChannelLayout,
    /// Decoded samples not handed out yet.
    pending: Vec<f32>,
    /// The time of `pending`'s first sample, once a frame said it.
    clock: Option<f64>,
    /// After a seek: samples before this time are dropped.
    skip_to: Option<f64>,
    eof: bool,
    done: bool,
}

impl AudioReader {
    /// Opens the best audio stream of `path` for `rate` Hz (8000 to 192000) and `channels`
    /// (1 or 2).
    pub fn open(path: &Path, rate: u32, channels: u16) -> Result<Self, MediaError> {
        if !(8_000..=192_000).contains(&rate) {
            return Err(MediaError::Argument(format!(
                "the sample rate must be 8000 to 192000 Hz, got {rate}"
            )));
        }
        let layout = match channels {
            1 => ChannelLayout::MONO,
            2 => ChannelLayout::STEREO,
            _ => {
                return Err(MediaError::Argument(format!(
                    "1 or 2 channels, got {channels}"
                )));
            }
        };
        let (input, index, base, decoder) =
            open_stream(path, Type::Audio)?.ok_or_else(|| MediaError::NoAudio {
                path: path.to_path_buf(),
            })?;
        let decoder = decoder.audio().map_err(decode_error(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            input,
            index,
            base,
            decoder,
            resampler: None,
            rate,
            channels,
            layout,
            pending: Vec::new(),
            clock: None,
            skip_to: None,
            eof: false,
            done: false,
        })
    }

    /// Moves to `t` seconds: the packet at or before it, then what comes before `t` is
    /// dropped, so that the next samples read start at `t`.
    pub fn seek(&mut self, t: f64) -> Result<(), MediaError> {
        let t = if t.is_finite() { t.max(0.0) } else { 0.0 };
        seek_input(&mut self.input, t, &self.path)?;
        self.decoder.flush();
        // The resampler holds samples from before the seek.
        self.resampler = None;
        self.pending.clear();
        self.clock = None;
        self.skip_to = Some(t);
        self.eof = false;
        self.done = false;
        Ok(())
    }

    /// The next piece (about a tenth of a second, interleaved), or `None` at the end.
    pub fn read(&mut self) -> Result<Option<Vec<f32>>, MediaError> {
        let piece = (self.rate as usize / 10).max(1) * self.channels as usize;
        while self.pending.len() < piece && !self.done {
            self.decode_more()?;
        }
        if self.pending.is_empty() {
            return Ok(None);
        }
        let n = piece.min(self.pending.len());
        let out: Vec<f32> = self.pending.drain(..n).collect();
        if out.iter().any(|v| !v.is_finite()) {
            return Err(MediaError::Decode {
                path: self.path.clone(),
                message: "the audio decodes to samples that are not finite numbers".into(),
            });
        }
        if let Some(c) = &mut self.clock {
            *c += (n / self.channels as usize) as f64 / f64::from(self.rate);
        }
        Ok(Some(out))
    }

    /// Decodes one packet's worth (or flushes at the end) into `pending`.
    fn decode_more(&mut self) -> Result<(), MediaError> {
        let mut decoded = ffmpeg::frame::Audio::empty();
        if self.decoder.receive_frame(&mut decoded).is_ok() {
            return self.take(&mut decoded);
        }
        if self.eof {
            // What the resampler still holds, then the end.
            let mut out = Vec::new();
            if let Some(r) = &mut self.resampler {
                let target = Sample::F32(sample::Type::Packed);
                for _ in 0..64 {
                    let mut converted = ffmpeg::frame::Audio::new(target, 4096, self.layout);
                    if r.flush(&mut converted).is_err() || converted.samples() == 0 {
                        break;
                    }
                    push_samples(&converted, self.channels, &mut out);
                }
            }
            self.push(None, out);
            self.done = true;
            return Ok(());
        }
        match self.input.packets().next() {
            Some((stream, packet)) => {
                // A damaged packet is skipped: the decoder resumes at what it can use.
                if stream.index() == self.index {
                    let _ = self.decoder.send_packet(&packet);
                }
            }
            None => {
                let _ = self.decoder.send_eof();
                self.eof = true;
            }
        }
        Ok(())
    }

    /// Converts one decoded frame and queues its samples.
    fn take(&mut self, frame: &mut ffmpeg::frame::Audio) -> Result<(), MediaError> {
        if frame.channel_layout().is_empty() {
            frame.set_channel_layout(ChannelLayout::default(frame.channels() as i32));
        }
        let time = frame
            .timestamp()
            .or(frame.pts())
            .map(|ts| seconds(ts, self.base));
        let target = Sample::F32(sample::Type::Packed);
        let r = match &mut self.resampler {
            Some(r) => r,
            None => self.resampler.insert(
                resampling::Context::get(
                    frame.format(),
                    frame.channel_layout(),
                    frame.rate(),
                    target,
                    self.layout,
                    self.rate,
                )
                .map_err(decode_error(&self.path))?,
            ),
        };
        // Room for all the input gives at the new rate: ffmpeg-next would allocate only as
        // many samples as came in, and an upsampler would fall behind.
        let room = frame.samples() * self.rate as usize / frame.rate().max(1) as usize + 64;
        let mut converted = ffmpeg::frame::Audio::new(target, room, self.layout);
        r.run(frame, &mut converted)
            .map_err(decode_error(&self.path))?;
        let mut out = Vec::new();
        push_samples(&converted, self.channels, &mut out);
        self.push(time, out);
        Ok(())
    }

    /// Queues converted samples that start at `time` (when the frame said), dropping what
    /// lies before a seek's target.
    fn push(&mut self, time: Option<f64>, mut samples: Vec<f32>) {
        if self.clock.is_none() && self.pending.is_empty() {
            self.clock = time.or(self.skip_to).or(Some(0.0));
        }
        if let (Some(target), Some(clock)) = (self.skip_to, self.clock) {
            let queued =
                (self.pending.len() / self.channels as usize) as f64 / f64::from(self.rate);
            let behind = target - (clock + queued);
            if behind > 0.0 {
                let drop = ((behind * f64::from(self.rate)).round() as usize
                    * self.channels as usize)
                    .min(samples.len());
                samples.drain(..drop);
                if self.pending.is_empty() {
                    self.clock =
                        Some(clock + (drop / self.channels as usize) as f64 / f64::from(self.rate));
                }
            }
            if !samples.is_empty() {
                self.skip_to = None;
            }
        }
        self.pending.extend_from_slice(&samples);
    }
}

fn push_samples(frame: &ffmpeg::frame::Audio, channels: u16, out: &mut Vec<f32>) {
    let n = frame.samples() * channels as usize;
    let bytes = &frame.data(0)[..n * 4];
    out.extend(
        bytes
            .chunks_exact(4)
            .map(|b| f32::from_ne_bytes([b[0], b[1], b[2], b[3]])),
    );
}
