use std::path::PathBuf;

use clap::Args;
use serde::Serialize;

use super::print_json;
use crate::fsutil::{AtomicOptions, write_atomic};
use crate::media::subtitles::{self, Cue, SubtitleFormat};

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  sous subtitles lesson/cereal.srt --json\n  sous subtitles lesson/cereal.srt --to vtt --out lesson/cereal.vtt"
)]
pub struct SubtitlesArgs {
    /// An SRT or WebVTT file.
    file: PathBuf,
    /// Convert to this format (needs --out).
    #[arg(long, value_enum, requires = "out")]
    to: Option<SubtitleFormat>,
    /// Where to write the converted file.
    #[arg(long, requires = "to")]
    out: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct CueList<'a> {
    cues: &'a [Cue],
}

pub fn run(args: SubtitlesArgs) -> anyhow::Result<()> {
    let track = subtitles::read(&args.file)?;
    if let (Some(format), Some(out)) = (args.to, &args.out) {
        write_atomic(
            out,
            subtitles::write_string(&track, format).as_bytes(),
            AtomicOptions::default(),
        )?;
        if args.json {
            return print_json(&serde_json::json!({"cues": track.cues().len(), "out": out}));
        }
        println!("wrote {} cues to {}", track.cues().len(), out.display());
        return Ok(());
    }
    if args.json {
        return print_json(&CueList { cues: track.cues() });
    }
    for cue in track.cues() {
        println!(
            "{:>9.3} {:>9.3}  {}",
            cue.start_secs,
            cue.end_secs,
            crate::fsutil::printable(&cue.text.replace('\n', " / "))
        );
    }
    Ok(())
}
