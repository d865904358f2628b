use std::path::PathBuf;

use anyhow::Context;
use clap::Subcommand;

use super::print_json;
use crate::fsutil::{AtomicOptions, write_atomic};
use crate::media::video;

#[derive(Debug, Subcommand)]
pub enum MediaCommand {
    /// Duration, size, frame rate and count, codecs and audio of a video file.
    #[command(after_help = "Example:\n  sous media probe lesson.mp4 --json")]
    Probe {
        /// The video file.
        file: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Write the frame shown at a time as a PNG (the last frame whose timestamp is <= SECS).
    #[command(after_help = "Example:\n  sous media frame lesson.mp4 --at 12.5 --out frame.png")]
    Frame {
        /// The video file.
        file: PathBuf,
        /// The time in seconds.
        #[arg(long)]
        at: f64,
        /// The PNG to write.
        #[arg(long)]
        out: PathBuf,
        /// Print what was written as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Write the audio track as a WAV file (32-bit float) at a chosen rate and channel count.
    #[command(
        after_help = "Example:\n  sous media audio lesson.mp4 --rate 16000 --channels 1 --out audio.wav"
    )]
    Audio {
        /// The video or audio file.
        file: PathBuf,
        /// Sample rate in Hz (the track is resampled).
        #[arg(long, default_value_t = 16000)]
        rate: u32,
        /// Channels: 1 mixes the track down to mono.
        #[arg(long, default_value_t = 1)]
        channels: u16,
        /// The WAV file to write.
        #[arg(long)]
        out: PathBuf,
        /// Print what was written as JSON.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: MediaCommand) -> anyhow::Result<()> {
    match cmd {
        MediaCommand::Probe { file, json } => {
            let p = video::probe(&file)?;
            if json {
                return print_json(&p);
            }
            println!(
                "{}: {}x{}, {:.3} fps, {} frames, {:.3} s, {}",
                file.display(),
                p.width,
                p.height,
                p.fps,
                p.frames,
                p.duration_secs,
                p.video_codec
            );
            match &p.audio {
                Some(a) => println!(
                    "  audio: {} Hz, {} channels, {}",
                    a.sample_rate, a.channels, a.codec
                ),
                None => println!("  no audio"),
            }
            Ok(())
        }
        MediaCommand::Frame {
            file,
            at,
            out,
            json,
        } => {
            let frame = video::frame_at(&file, at)?;
            super::write_png(&out, &frame.image)?;
            if json {
                print_json(&serde_json::json!({
                    "out": out, "time_secs": frame.time_secs,
                    "width": frame.image.width(), "height": frame.image.height(),
                }))
            } else {
                println!(
                    "wrote {} (the frame at {:.3} s)",
                    out.display(),
                    frame.time_secs
                );
                Ok(())
            }
        }
        MediaCommand::Audio {
            file,
            rate,
            channels,
            out,
            json,
        } => {
            let pcm = video::audio(&file, rate, channels)?;
            let spec = hound::WavSpec {
                channels,
                sample_rate: rate,
                bits_per_sample: 32,
                sample_format: hound::SampleFormat::Float,
            };
            let mut bytes = std::io::Cursor::new(Vec::new());
            {
                let mut writer = hound::WavWriter::new(&mut bytes, spec)
                    .with_context(|| format!("{}: cannot write the WAV", out.display()))?;
                for s in &pcm {
                    writer
                        .write_sample(*s)
                        .with_context(|| format!("{}: cannot write the WAV", out.display()))?;
                }
                writer
                    .finalize()
                    .with_context(|| format!("{}: cannot write the WAV", out.display()))?;
            }
            write_atomic(&out, bytes.get_ref(), AtomicOptions::default())?;
            let secs = pcm.len() as f64 / (rate as f64 * channels as f64);
            if json {
                print_json(&serde_json::json!({
                    "out": out, "sample_rate": rate, "channels": channels,
                    "samples": pcm.len() / channels as usize, "duration_secs": secs,
                }))
            } else {
                println!(
                    "wrote {} ({secs:.3} s at {rate} Hz, {channels} channels)",
                    out.display()
                );
                Ok(())
            }
        }
    }
}
