//! Subtitle cues and lookup by time.

use serde::{Deserialize, Serialize};

/// One subtitle cue: plain text (styling stripped) shown from `start_secs` to `end_secs`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cue {
    pub start_secs: f64,
    pub end_secs: f64,
    pub text: String,
}

/// The cues of one subtitle file, in file order (cues may overlap).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SubtitleTrack {
    cues: Vec<Cue>,
}

impl SubtitleTrack {
    pub fn new(cues: Vec<Cue>) -> Self {
        Self { cues }
    }

    pub fn cues(&self) -> &[Cue] {
        &self.cues
    }

    /// The cues, to edit (the studio's cue editor).
    pub fn cues_mut(&mut self) -> &mut Vec<Cue> {
        &mut self.cues
    }

    /// Sorts the cues by start time (stable: overlapping cues keep their order).
    pub fn sort(&mut self) {
        self.cues
            .sort_by(|a, b| a.start_secs.total_cmp(&b.start_secs));
    }

    pub fn is_empty(&self) -> bool {
        self.cues.is_empty()
    }

    /// The cues shown at `t_secs` (start inclusive, end exclusive), in file order.
    pub fn cues_at(&self, t_secs: f64) -> impl Iterator<Item = &Cue> {
        self.cues
            .iter()
            .filter(move |c| c.start_secs <= t_secs && t_secs < c.end_secs)
    }

    /// The text shown at `t_secs`: every active cue, joined by new lines; `None` if silent.
    pub fn text_at(&self, t_secs: f64) -> Option<String> {
        let texts: Vec<&str> = self.cues_at(t_secs).map(|c| c.text.as_str()).collect();
        (!texts.is_empty()).then(|| texts.join("\n"))
    }

    /// The text of every cue that overlaps `[start_secs, end_secs)`, joined by spaces, with
    /// line breaks inside cues turned into spaces: a segment's subtitle text.
    pub fn text_between(&self, start_secs: f64, end_secs: f64) -> String {
        self.cues
            .iter()
            .filter(|c| c.start_secs < end_secs && c.end_secs > start_secs)
            .map(|c| c.text.split_whitespace().collect::<Vec<_>>().join(" "))
            .filter(|t| !t.is_empty())
            .collect::<Vec<_>>()
            .join(" ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cue(start_secs: f64, end_secs: f64, text: &str) -> Cue {
        Cue {
            start_secs,
            end_secs,
            text: text.into(),
        }
    }

    #[test]
    fn lookup_by_time_handles_overlaps_and_gaps() {
        let track = SubtitleTrack::new(vec![
            cue(0.0, 2.0, "take the bowl"),
            cue(1.5, 3.0, "and the milk"),
            cue(5.0, 6.0, "pour\nit"),
        ]);
        assert_eq!(track.text_at(1.0).as_deref(), Some("take the bowl"));
        assert_eq!(
            track.text_at(1.75).as_deref(),
            Some("take the bowl\nand the milk")
        );
        assert_eq!(track.text_at(2.0).as_deref(), Some("and the milk"));
        assert_eq!(track.text_at(4.0), None);
        assert_eq!(track.text_between(2.5, 5.5), "and the milk pour it");
        assert_eq!(track.text_between(3.0, 5.0), "");
    }
}
