//! WebVTT (.vtt): a `WEBVTT` header, then cues, NOTE, STYLE and REGION blocks.

use super::LineError;
use super::cue::Cue;
use super::text::{cue_text, format_timestamp, parse_timing};

pub(super) fn parse(text: &str) -> Result<Vec<Cue>, LineError> {
    let lines: Vec<&str> = text.lines().map(|l| l.trim_end_matches('\r')).collect();
    let header_ok = lines.first().is_some_and(|l| {
        l.strip_prefix("WEBVTT")
            .is_some_and(|rest| rest.is_empty() || rest.starts_with([' ', '\t']))
    });
    if !header_ok {
        return Err(LineError::new(
            1,
            "missing the 'WEBVTT' header on the first line",
        ));
    }
    let blank = |l: &str| l.trim().is_empty();
    let mut i = 1;
    // The header block runs to the first blank line.
    while i < lines.len() && !blank(lines[i]) {
        if lines[i].contains("-->") {
            return Err(LineError::new(
                i + 1,
                "a blank line must follow the WEBVTT header",
            ));
        }
        i += 1;
    }
    let mut cues = Vec::new();
    while i < lines.len() {
        if blank(lines[i]) {
            i += 1;
            continue;
        }
        let keyword = lines[i].split([' ', '\t']).next().unwrap_or("");
        if matches!(keyword, "NOTE" | "STYLE" | "REGION") && !lines[i].contains("-->") {
            while i < lines.len() && !blank(lines[i]) {
                i += 1;
            }
            continue;
        }
        if !lines[i].contains("-->") {
            // A cue identifier; the timing line must follow.
            i += 1;
            if i >= lines.len() || !lines[i].contains("-->") {
                return Err(LineError::new(
                    i.min(lines.len() - 1) + 1,
                    "expected a timing line 'start --> end' after the cue identifier",
                ));
            }
        }
        let (start_secs, end_secs) =
            parse_timing(lines[i]).map_err(|m| LineError::new(i + 1, m))?;
        i += 1;
        let first = i;
        while i < lines.len() && !blank(lines[i]) {
            if lines[i].contains("-->") {
                return Err(LineError::new(
                    i + 1,
                    "a blank line must end a cue before the next timing line",
                ));
            }
            i += 1;
        }
        let text = cue_text(&lines[first..i]);
        super::check_cue_length(&text, first + 1)?;
        cues.push(Cue {
            start_secs,
            end_secs,
            text,
        });
    }
    Ok(cues)
}

pub(super) fn write(cues: &[Cue]) -> String {
    let mut out = String::from("WEBVTT\n\n");
    for cue in cues {
        let text = cue
            .text
            .replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;");
        out.push_str(&format!(
            "{} --> {}\n{}\n\n",
            format_timestamp(cue.start_secs, '.'),
            format_timestamp(cue.end_secs, '.'),
            text
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = "WEBVTT - cooking\nKind: captions\n\nSTYLE\n::cue { color: yellow }\n\n\
        NOTE this is a comment\nspanning lines\n\nintro\n00:01.000 --> 00:02.500 align:start line:0\n\
        <v Chef>Take the <b>bowl</b>\n\n00:00:02.000 --> 00:00:04.000\nPour &amp; stir\n";

    #[test]
    fn reads_blocks_settings_and_tags() {
        let cues = parse(SAMPLE).unwrap();
        assert_eq!(cues.len(), 2);
        assert_eq!((cues[0].start_secs, cues[0].end_secs), (1.0, 2.5));
        assert_eq!(cues[0].text, "Take the bowl");
        assert_eq!(cues[1].text, "Pour & stir");
    }

    #[test]
    fn malformed_files_name_the_line() {
        assert_eq!(
            parse("1\n00:01.000 --> 00:02.000\nx\n").unwrap_err().line,
            1
        );
        let err = parse("WEBVTT\n\n00:01.000 --> 00:0x.000\nx\n").unwrap_err();
        assert_eq!(err.line, 3);
        let err = parse("WEBVTT\n\nid\nnot a timing\n").unwrap_err();
        assert_eq!(err.line, 4);
        let err = parse("WEBVTT\n\n00:03.000 --> 00:02.000\nx\n").unwrap_err();
        assert!(err.message.contains("before it starts"));
    }

    #[test]
    fn round_trips_with_escapes() {
        let cues = parse(SAMPLE).unwrap();
        let written = write(&cues);
        assert!(written.contains("Pour &amp; stir"));
        assert_eq!(parse(&written).unwrap(), cues);
    }
}
