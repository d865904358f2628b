//! SubRip (.srt): numbered cues, `HH:MM:SS,mmm --> HH:MM:SS,mmm`, text, a blank line.

use super::LineError;
use super::cue::Cue;
use super::text::{cue_text, format_timestamp, looks_like_timing, parse_timing};

pub(super) fn parse(text: &str) -> Result<Vec<Cue>, LineError> {
    let lines: Vec<&str> = text.lines().map(|l| l.trim_end_matches('\r')).collect();
    let is_index = |l: &str| !l.trim().is_empty() && l.trim().bytes().all(|b| b.is_ascii_digit());
    let mut cues = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if lines[i].trim().is_empty() {
            i += 1;
            continue;
        }
        if is_index(lines[i]) {
            i += 1;
            if i >= lines.len() || !looks_like_timing(lines[i]) {
                return Err(LineError::new(
                    i.min(lines.len() - 1) + 1,
                    "expected a timing line 'start --> end' after the cue number",
                ));
            }
        } else if !looks_like_timing(lines[i]) {
            return Err(LineError::new(
                i + 1,
                format!(
                    "expected a cue number or a timing line, found '{}'",
                    crate::fsutil::excerpt(lines[i].trim())
                ),
            ));
        }
        let (start_secs, end_secs) =
            parse_timing(lines[i]).map_err(|m| LineError::new(i + 1, m))?;
        i += 1;
        let first = i;
        while i < lines.len() && !lines[i].trim().is_empty() {
            // A cue that follows without a blank line: its number and timing line.
            if looks_like_timing(lines[i]) && parse_timing(lines[i]).is_ok() {
                break;
            }
            if is_index(lines[i]) && i + 1 < lines.len() && looks_like_timing(lines[i + 1]) {
                break;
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
    let mut out = String::new();
    for (n, cue) in cues.iter().enumerate() {
        out.push_str(&format!(
            "{}\n{} --> {}\n{}\n\n",
            n + 1,
            format_timestamp(cue.start_secs, ','),
            format_timestamp(cue.end_secs, ','),
            cue.text
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_crlf_tags_and_missing_blank_lines() {
        let text = "1\r\n00:00:00,500 --> 00:00:02,000\r\n<i>Take</i> the bowl\r\nfrom the shelf\r\n\r\n\
                    2\r\n00:00:01,500 --> 00:00:03,000 X1:10 X2:20\r\nPour milk\r\n3\r\n00:00:04,000 --> 00:00:05,000\r\nDone\r\n";
        let cues = parse(text).unwrap();
        assert_eq!(cues.len(), 3);
        assert_eq!(cues[0].text, "Take the bowl\nfrom the shelf");
        assert_eq!((cues[1].start_secs, cues[1].end_secs), (1.5, 3.0));
        assert_eq!(cues[1].text, "Pour milk");
        assert_eq!(cues[2].text, "Done");
    }

    #[test]
    fn cue_numbers_are_optional_and_text_may_be_empty() {
        let cues =
            parse("00:00:01,000 --> 00:00:02,000\nhello\n\n2\n00:00:03,000 --> 00:00:04,000\n")
                .unwrap();
        assert_eq!(cues.len(), 2);
        assert_eq!(cues[1].text, "");
    }

    #[test]
    fn errors_carry_line_numbers() {
        let err =
            parse("1\n00:00:01,000 --> 00:00:02,000\nok\n\n2\n00:00:0x,000 --> 00:00:04,000\n")
                .unwrap_err();
        assert_eq!(err.line, 6);
        assert!(err.message.contains("bad timestamp"), "{}", err.message);
        let err = parse("1\n00:00:01,000 -> 00:00:02,000\nhi\n").unwrap_err();
        assert_eq!(err.line, 2);
        let err = parse("1\n00:00:03,000 --> 00:00:02,000\nhi\n").unwrap_err();
        assert!(err.message.contains("before it starts"));
        let err = parse("hello there\n").unwrap_err();
        assert_eq!(err.line, 1);
        let err = parse("1\nhello\n").unwrap_err();
        assert_eq!(err.line, 2);
    }

    #[test]
    fn round_trips() {
        let cues = parse(
            "1\n00:00:00,500 --> 00:00:02,000\na\nb\n\n2\n01:00:00,000 --> 01:00:01,250\nc\n\n",
        )
        .unwrap();
        assert_eq!(parse(&write(&cues)).unwrap(), cues);
        assert!(write(&cues).starts_with("1\n00:00:00,500 --> 00:00:02,000\na\nb\n\n2\n"));
    }
}
