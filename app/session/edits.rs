//! Edits of the lesson through the session: segments, steps, captions, edge drags, undo
//! and redo, each an undo step (keystrokes in one field merged into one).

use std::time::Instant;

use super::clock::decode_audio;
use super::{Edge, EdgeDrag, Session, Span};
use crate::lesson::{Lesson, Provenance, Segment, StepEntry};

impl Session {
    // ---- edits -------------------------------------------------------------------------

    /// A text edit merged with the previous keystrokes of the same field into one undo step.
    pub(crate) fn text_edit(&mut self, label: &str, segment: usize, f: impl FnOnce(&mut Lesson)) {
        let merge = self.merges_text_edit(label, segment) && self.doc.undo_label() == Some(label);
        if merge {
            f(self.doc.lesson_mut_untracked());
        } else {
            self.doc.edit(label, f);
        }
        self.note_text_edit(label, segment);
    }

    /// Whether a keystroke in field `label` of item `index` continues the last text edit.
    pub(crate) fn merges_text_edit(&self, label: &str, index: usize) -> bool {
        self.last_text_edit
            .as_ref()
            .is_some_and(|(l, s, at)| l == label && *s == index && at.elapsed().as_secs_f64() < 2.0)
    }

    pub(crate) fn note_text_edit(&mut self, label: &str, index: usize) {
        self.last_text_edit = Some((label.to_string(), index, Instant::now()));
    }

    /// The next text edit starts a new undo step.
    pub(crate) fn end_text_merge(&mut self) {
        self.last_text_edit = None;
    }

    pub(crate) fn edit(&mut self, label: &str, f: impl FnOnce(&mut Lesson)) {
        self.last_text_edit = None;
        self.doc.edit(label, f);
    }

    pub fn undo(&mut self) {
        self.last_text_edit = None;
        let audio = self.doc.lesson().audio.clone();
        if !self.doc.undo() {
            return;
        }
        self.after_history_step(audio);
    }

    pub fn redo(&mut self) {
        self.last_text_edit = None;
        let audio = self.doc.lesson().audio.clone();
        if !self.doc.redo() {
            return;
        }
        self.after_history_step(audio);
    }

    /// After undo or redo: the selections stay in range, and a narration that changed plays.
    pub(super) fn after_history_step(&mut self, audio_before: Option<String>) {
        self.clamp_selection();
        let n = self.doc.cues().map_or(0, |c| c.cues().len());
        self.teacher.selected_cue = self.teacher.selected_cue.filter(|&i| i < n);
        if self.doc.lesson().audio != audio_before {
            self.reattach_sound();
        }
    }

    /// Plays and draws the lesson's narration, else the video's own sound.
    pub(crate) fn reattach_sound(&mut self) {
        self.waveform.clear();
        let loaded = &self.doc.loaded;
        let source = match (&loaded.lesson.audio, &self.video) {
            (Some(rel), _) => Some(loaded.resolve(rel)),
            (None, Some(v)) if v.probe.audio.is_some() => Some(v.path.clone()),
            _ => None,
        };
        match source {
            Some(path) => self.set_audio_source(decode_audio(path)),
            None => {
                self.clock.detach_audio();
                self.audio = None;
            }
        }
    }

    pub(super) fn clamp_selection(&mut self) {
        let n = self.doc.lesson().segments.len();
        self.selected = match self.selected {
            _ if n == 0 => None,
            Some(i) => Some(i.min(n - 1)),
            None => Some(0),
        };
    }

    /// Where a new span (segment or cue) fits at the playhead: from it, at most `max_secs`,
    /// up to the next of `spans` (start, end) or the end of the timeline, on frames.
    /// `Err(Some(i))`: the playhead is inside span `i`; `Err(None)`: there is no room.
    pub(crate) fn room_at_playhead(
        &self,
        spans: &[(f64, f64)],
        max_secs: f64,
    ) -> Result<(f64, f64), Option<usize>> {
        let t = self.snap(self.clock.position_secs());
        if let Some(i) = spans.iter().position(|&(s, e)| t >= s && t < e) {
            return Err(Some(i));
        }
        let next = spans
            .iter()
            .map(|&(s, _)| s)
            .filter(|&s| s > t)
            .fold(self.duration_secs(), f64::min);
        let end = self.snap((t + max_secs).min(next));
        if end - t < self.frame_step_secs() * 0.5 {
            return Err(None);
        }
        Ok((t, end))
    }

    /// Adds a segment at the playhead: up to 3 s long, in the gap it falls in.
    pub fn add_segment(&mut self) {
        let spans: Vec<(f64, f64)> = (self.doc.lesson().segments.iter())
            .map(|s| (s.start_secs, s.end_secs))
            .collect();
        let (t, end) = match self.room_at_playhead(&spans, 3.0) {
            Ok(room) => room,
            Err(Some(i)) => {
                self.notices.info(format!(
                    "the playhead is inside segment {}: split it (Edit > Split) or move the playhead",
                    i + 1
                ));
                return;
            }
            Err(None) => {
                self.notices.info("no room for a segment at the playhead");
                return;
            }
        };
        let segment = Segment {
            start_secs: t,
            end_secs: end,
            steps: Vec::new(),
            caption: None,
            subtitle: None,
        };
        let mut index = 0;
        self.edit("add segment", |l| {
            index = l.segments.iter().filter(|s| s.start_secs < t).count();
            l.segments.insert(index, segment);
        });
        self.selected = Some(index);
    }

    /// Splits the selected segment at the playhead; the steps stay with the first part.
    pub fn split_segment(&mut self) {
        let Some(i) = self.selected else { return };
        let t = self.snap(self.clock.position_secs());
        let Some(s) = self.doc.lesson().segments.get(i) else {
            return;
        };
        if !(t > s.start_secs && t < s.end_secs) {
            self.notices
                .info("move the playhead inside the selected segment to split it");
            return;
        }
        self.edit("split segment", |l| {
            let mut second = l.segments[i].clone();
            l.segments[i].end_secs = t;
            second.start_secs = t;
            second.steps.clear();
            second.caption = None;
            second.subtitle = None;
            l.segments.insert(i + 1, second);
        });
    }

    /// Merges the selected segment with the next one.
    pub fn merge_segment(&mut self) {
        let Some(i) = self.selected else { return };
        if i + 1 >= self.doc.lesson().segments.len() {
            self.notices
                .info("the selected segment has no next segment to merge with");
            return;
        }
        self.edit("merge segments", |l| {
            let next = l.segments.remove(i + 1);
            let seg = &mut l.segments[i];
            seg.end_secs = seg.end_secs.max(next.end_secs);
            seg.steps.extend(next.steps);
            seg.caption = match (seg.caption.take(), next.caption) {
                (Some(a), Some(b)) => Some(format!("{a}; {b}")),
                (a, b) => a.or(b),
            };
            seg.subtitle = match (seg.subtitle.take(), next.subtitle) {
                (Some(a), Some(b)) => Some(format!("{a} {b}")),
                (a, b) => a.or(b),
            };
        });
    }

    pub fn delete_segment(&mut self) {
        let Some(i) = self.selected else { return };
        if i >= self.doc.lesson().segments.len() {
            return;
        }
        self.edit("delete segment", |l| {
            l.segments.remove(i);
        });
        self.clamp_selection();
    }

    pub fn select(&mut self, index: usize) {
        if index < self.doc.lesson().segments.len() {
            self.selected = Some(index);
        }
    }

    pub(super) fn select_next(&mut self, forward: bool) {
        let n = self.doc.lesson().segments.len();
        if n == 0 {
            return;
        }
        self.selected = Some(match self.selected {
            None => 0,
            Some(i) if forward => (i + 1) % n,
            Some(i) => (i + n - 1) % n,
        });
        if let Some(i) = self.selected {
            let t = self.doc.lesson().segments[i].start_secs;
            self.clock.seek(t);
        }
    }

    /// Sets the steps of a segment from the editor; a generated step that is changed
    /// becomes `edited`.
    pub fn set_step(&mut self, segment: usize, index: usize, text: String) {
        self.edit("edit step", |l| {
            if let Some(e) = l
                .segments
                .get_mut(segment)
                .and_then(|s| s.steps.get_mut(index))
                && e.step != text
            {
                e.step = text;
                if e.provenance == Provenance::Generated {
                    e.provenance = Provenance::Edited;
                }
            }
        });
    }

    pub fn add_step(&mut self, segment: usize, text: &str) {
        self.edit("add step", |l| {
            if let Some(s) = l.segments.get_mut(segment) {
                s.steps.push(StepEntry {
                    step: text.to_string(),
                    provenance: Provenance::Manual,
                    model: None,
                });
            }
        });
    }

    pub fn delete_step(&mut self, segment: usize, index: usize) {
        self.edit("delete step", |l| {
            if let Some(s) = l.segments.get_mut(segment)
                && index < s.steps.len()
            {
                s.steps.remove(index);
            }
        });
    }

    /// Moves step `from` of a segment to position `to` (before the step now there).
    pub fn move_step(&mut self, segment: usize, from: usize, to: usize) {
        self.edit("reorder steps", |l| {
            if let Some(s) = l.segments.get_mut(segment)
                && from < s.steps.len()
            {
                let step = s.steps.remove(from);
                let to = if to > from { to - 1 } else { to };
                s.steps.insert(to.min(s.steps.len()), step);
            }
        });
    }

    /// One step of dragging a segment's or a cue's edge.
    pub(super) fn drag_edge(&mut self, drag: EdgeDrag) {
        match drag {
            EdgeDrag::Begin { span, .. } => match span {
                Span::Segment(i) => {
                    self.doc.checkpoint("move segment edge");
                    self.select(i);
                }
                Span::Cue(i) => {
                    self.doc.checkpoint("move cue edge");
                    self.teacher.selected_cue = Some(i);
                }
            },
            EdgeDrag::Move { span, edge, secs } => {
                let t = self.snap(secs);
                let frame = self.frame_step_secs();
                let duration = self.duration_secs();
                match span {
                    Span::Segment(i) => {
                        let l = self.doc.lesson_mut_untracked();
                        let prev_end = if i > 0 {
                            l.segments.get(i - 1).map_or(0.0, |s| s.end_secs)
                        } else {
                            0.0
                        };
                        let next_start = l.segments.get(i + 1).map_or(duration, |s| s.start_secs);
                        let Some(seg) = l.segments.get_mut(i) else {
                            return;
                        };
                        match edge {
                            Edge::End => {
                                seg.end_secs = t.clamp(
                                    seg.start_secs + frame,
                                    next_start.max(seg.start_secs + frame),
                                )
                            }
                            Edge::Start => {
                                seg.start_secs = t
                                    .clamp(prev_end.min(seg.end_secs - frame), seg.end_secs - frame)
                            }
                        }
                    }
                    Span::Cue(i) => {
                        if let Some(c) = self.doc.cues_mut_untracked().and_then(|c| c.get_mut(i)) {
                            match edge {
                                Edge::End => {
                                    c.end_secs = t.clamp(
                                        c.start_secs + frame,
                                        duration.max(c.start_secs + frame),
                                    )
                                }
                                Edge::Start => {
                                    c.start_secs = t.clamp(0.0, (c.end_secs - frame).max(0.0))
                                }
                            }
                        }
                    }
                }
            }
            EdgeDrag::End { span } => {
                if let Span::Cue(i) = span {
                    // A start dragged past another cue's: keep the order, and the selection.
                    self.teacher.selected_cue = self.doc.sort_cues_untracked(i);
                    self.end_text_merge();
                }
                self.doc.end_gesture();
            }
        }
    }
}
