//! Shared pieces of the SRT and WebVTT syntax: timestamps, timing lines and cue text.

use crate::fsutil::excerpt;

use crate::limits::TIMESTAMP_HOURS as MAX_HOURS;

/// Parses `HH:MM:SS,mmm`, `HH:MM:SS.mmm` or `MM:SS.mmm` (hours of any width, 1 to 3
/// fraction digits) into seconds.
pub fn parse_timestamp(text: &str) -> Result<f64, String> {
    let bad = || format!("bad timestamp '{}' (expected HH:MM:SS,mmm)", excerpt(text));
    let (clock, fraction) = text.split_once([',', '.']).ok_or_else(bad)?;
    if fraction.is_empty() || fraction.len() > 3 || !fraction.bytes().all(|b| b.is_ascii_digit()) {
        return Err(bad());
    }
    let parts: Vec<&str> = clock.split(':').collect();
    let (hours, minutes, seconds) = match parts.as_slice() {
        [h, m, s] => (*h, *m, *s),
        [m, s] => ("0", *m, *s),
        _ => return Err(bad()),
    };
    let number = |s: &str, width: Option<usize>| -> Result<u64, String> {
        if s.is_empty()
            || !s.bytes().all(|b| b.is_ascii_digit())
            || width.is_some_and(|w| s.len() != w)
        {
            return Err(bad());
        }
        s.parse().map_err(|_| bad())
    };
    let h = number(hours, None)?;
    let m = number(minutes, Some(2))?;
    let s = number(seconds, Some(2))?;
    if m >= 60 || s >= 60 {
        return Err(format!(
            "bad timestamp '{}' (minutes and seconds must be below 60)",
            excerpt(text)
        ));
    }
    let frac: f64 = format!("0.{fraction}").parse().map_err(|_| bad())?;
    // No cue is a century long; a bigger hour count is a damaged file (and would overflow).
    if h > MAX_HOURS {
        return Err(format!(
            "bad timestamp '{}' (more than {MAX_HOURS} hours)",
            excerpt(text)
        ));
    }
    Ok((h * 3600 + m * 60 + s) as f64 + frac)
}

/// Formats seconds as `HH:MM:SS` followed by `sep` and milliseconds.
pub fn format_timestamp(secs: f64, sep: char) -> String {
    let total_ms = (secs.max(0.0) * 1000.0).round() as u64;
    let (h, rest) = (total_ms / 3_600_000, total_ms % 3_600_000);
    let (m, rest) = (rest / 60_000, rest % 60_000);
    let (s, ms) = (rest / 1000, rest % 1000);
    format!("{h:02}:{m:02}:{s:02}{sep}{ms:03}")
}

/// Whether a line is meant as a timing line (it has an arrow-like separator).
pub fn looks_like_timing(line: &str) -> bool {
    line.contains("-->") || line.contains("->") && line.split("->").count() == 2 && has_clock(line)
}

fn has_clock(line: &str) -> bool {
    line.split_whitespace()
        .next()
        .is_some_and(|w| w.contains(':') && w.bytes().next().is_some_and(|b| b.is_ascii_digit()))
}

/// Parses `start --> end [settings]`; cue settings after the end time are ignored.
pub fn parse_timing(line: &str) -> Result<(f64, f64), String> {
    let Some((start, rest)) = line.split_once("-->") else {
        return Err(format!(
            "bad timing line '{}' (expected 'start --> end')",
            excerpt(line.trim())
        ));
    };
    let start_secs = parse_timestamp(start.trim())?;
    let end_text = rest.split_whitespace().next().unwrap_or("");
    let end_secs = parse_timestamp(end_text)?;
    if end_secs < start_secs {
        return Err(format!(
            "cue ends at {} before it starts at {}",
            excerpt(end_text),
            excerpt(start.trim())
        ));
    }
    Ok((start_secs, end_secs))
}

/// Removes styling from cue text: HTML-like tags (`<i>`, `<font ..>`, `<c.loud>`, `<v Bob>`,
/// `<00:00:01.000>`), ASS override blocks (`{\an8}`), and decodes character references.
pub fn strip_styling(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if c == '<' {
            if let Some(end) = rest.find('>') {
                let inner = &rest[1..end];
                let first = inner.chars().next();
                if first.is_some_and(|f| f == '/' || f.is_ascii_alphanumeric())
                    && !inner.contains('<')
                {
                    rest = &rest[end + 1..];
                    continue;
                }
            }
        } else if c == '{' && rest[1..].starts_with('\\') {
            if let Some(end) = rest.find('}') {
                rest = &rest[end + 1..];
                continue;
            }
        } else if c == '&'
            && let Some((decoded, len)) = decode_entity(rest)
        {
            out.push(decoded);
            rest = &rest[len..];
            continue;
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

fn decode_entity(text: &str) -> Option<(char, usize)> {
    let end = text[..text.len().min(12)].find(';')?;
    let name = &text[1..end];
    let c = match name {
        "amp" => '&',
        "lt" => '<',
        "gt" => '>',
        "quot" => '"',
        "apos" => '\'',
        "nbsp" => '\u{a0}',
        "lrm" => '\u{200e}',
        "rlm" => '\u{200f}',
        _ => {
            let code =
                if let Some(hex) = name.strip_prefix("#x").or_else(|| name.strip_prefix("#X")) {
                    u32::from_str_radix(hex, 16).ok()?
                } else {
                    name.strip_prefix('#')?.parse().ok()?
                };
            char::from_u32(code)?
        }
    };
    Some((c, end + 1))
}

/// Joins the payload lines of a cue after stripping styling; blank results are dropped.
pub fn cue_text(lines: &[&str]) -> String {
    lines
        .iter()
        .map(|l| strip_styling(l).trim().to_string())
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_parse_and_format() {
        assert_eq!(parse_timestamp("00:00:01,500").unwrap(), 1.5);
        assert_eq!(parse_timestamp("01:02:03.004").unwrap(), 3723.004);
        assert_eq!(parse_timestamp("02:03.25").unwrap(), 123.25);
        assert_eq!(parse_timestamp("100:00:00,000").unwrap(), 360000.0);
        for bad in [
            "1:2:3,4",
            "00:60:00,000",
            "00:00:00",
            "aa:00:00,000",
            "00:00:00,1234",
            "",
        ] {
            assert!(parse_timestamp(bad).is_err(), "{bad}");
        }
        assert_eq!(format_timestamp(3723.004, ','), "01:02:03,004");
        assert_eq!(format_timestamp(1.9996, '.'), "00:00:02.000");
    }

    #[test]
    fn timing_lines_ignore_settings_and_reject_backwards_cues() {
        assert_eq!(
            parse_timing("00:00:01.000 --> 00:00:02.000 align:start position:10%").unwrap(),
            (1.0, 2.0)
        );
        assert!(
            parse_timing("00:00:02,000 --> 00:00:01,000")
                .unwrap_err()
                .contains("before")
        );
        assert!(parse_timing("00:00:01,000 -> 00:00:02,000").is_err());
        assert!(looks_like_timing("00:00:01,000 -> 00:00:02,000"));
        assert!(!looks_like_timing("take the bowl -> then pour"));
    }

    #[test]
    fn styling_is_stripped() {
        assert_eq!(
            strip_styling("<i>take</i> the <font color=\"red\">bowl</font>"),
            "take the bowl"
        );
        assert_eq!(
            strip_styling("{\\an8}<v Chef>pour <00:00:01.000><c.loud>milk</c>"),
            "pour milk"
        );
        assert_eq!(
            strip_styling("salt &amp; pepper &lt;3 &#233;"),
            "salt & pepper <3 é"
        );
        assert_eq!(strip_styling("a < b and c > d"), "a < b and c > d");
    }
}
