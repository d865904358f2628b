//! `sous transcribe`: speech to subtitle cues with Whisper weights.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use serde::Serialize;

use super::print_json;
use crate::features::whisper::{Whisper, transcribe_error};
use crate::fsutil::{AtomicOptions, write_atomic};
use crate::media::subtitles::{self, Cue, SubtitleFormat, SubtitleTrack};
use crate::progress::Progress;
use crate::settings::{Settings, default_settings_file};

#[derive(Debug, Args)]
#[command(
    after_help = "The Whisper folder is --whisper, else $SOUS_WHISPER, else the one last chosen (in the studio or here). It holds a Hugging Face checkpoint (config.json, model.safetensors, tokenizer.json) or a CTranslate2 model as faster-whisper writes it (model.bin, config.json, tokenizer.json).

Examples:
  sous transcribe narration.wav --whisper whisper-tiny.en --out narration.srt
  sous transcribe lesson/video.mp4 --out lesson/video.vtt --json"
)]
pub struct TranscribeArgs {
    /// An audio or video file (anything FFmpeg reads).
    audio: PathBuf,
    /// The Whisper folder (either layout).
    #[arg(long, env = "SOUS_WHISPER")]
    whisper: Option<PathBuf>,
    /// Where to write the cues: an .srt or .vtt file (without it the cues are printed).
    #[arg(long)]
    out: Option<PathBuf>,
    /// The subtitle format (default: from the extension of --out).
    #[arg(long, value_enum)]
    format: Option<SubtitleFormat>,
    /// Greedy decoding only: no fallback to higher temperatures.
    #[arg(long)]
    no_fallback: bool,
    /// Do not condition each window on the text before it.
    #[arg(long)]
    no_previous_text: bool,
    /// The seed of the fallback sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print JSON (the cues, the model and the timing).
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Report<'a> {
    audio: &'a PathBuf,
    whisper: &'a PathBuf,
    layout: &'static str,
    audio_secs: f64,
    elapsed_secs: f64,
    out: Option<&'a PathBuf>,
    cues: &'a [Cue],
}

pub fn run(args: TranscribeArgs) -> anyhow::Result<()> {
    let settings_file = default_settings_file();
    let settings = Settings::load(settings_file.as_deref());
    let whisper = match args
        .whisper
        .clone()
        .or_else(|| settings.whisper_dir.clone())
    {
        Some(w) => w,
        None => anyhow::bail!(
            "no Whisper folder: give --whisper DIR (or set SOUS_WHISPER); {}",
            crate::features::whisper::FOLDER_HELP
        ),
    };
    let audio_secs = crate::media::audio_duration(&args.audio)?;
    let started = Instant::now();
    let mut model = Whisper::load(&whisper, &candle_core::Device::Cpu)?;
    if args.whisper.is_some() {
        Settings::remember_whisper_dir(settings_file.as_deref(), &whisper);
    }
    if args.no_fallback {
        model.options.temperatures = vec![0.0];
    }
    model.options.condition_on_previous_text = !args.no_previous_text;
    model.options.seed = args.seed;
    let progress = Progress::new("transcribing", audio_secs.ceil() as u64, "s");
    let mut done = 0u64;
    let cues = model
        .transcribe_file(&args.audio, &mut |secs| {
            let now = (secs.min(audio_secs).floor() as u64).max(done);
            progress.inc(now - done);
            done = now;
        })
        .map_err(|e| anyhow::anyhow!(transcribe_error(&whisper, &args.audio, &e)))?;
    progress.finish();
    let elapsed = started.elapsed().as_secs_f64();
    if let Some(out) = &args.out {
        let format = args
            .format
            .unwrap_or_else(|| SubtitleFormat::detect(out, ""));
        let track = SubtitleTrack::new(cues.clone());
        write_atomic(
            out,
            subtitles::write_string(&track, format).as_bytes(),
            AtomicOptions::default(),
        )
        .with_context(|| format!("writing the cues to {}", out.display()))?;
    }
    if args.json {
        return print_json(&Report {
            audio: &args.audio,
            whisper: &whisper,
            layout: model.layout().name(),
            audio_secs,
            elapsed_secs: elapsed,
            out: args.out.as_ref(),
            cues: &cues,
        });
    }
    match &args.out {
        Some(out) => println!(
            "{} cue(s) from {:.1} s of audio in {:.1} s, written to {}",
            cues.len(),
            audio_secs,
            elapsed,
            out.display()
        ),
        None => {
            for c in &cues {
                println!("{:>9.3} {:>9.3}  {}", c.start_secs, c.end_secs, c.text);
            }
        }
    }
    Ok(())
}
