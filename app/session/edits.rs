//! Edits of the lesson through the session: segments, steps, captions, edge drags, undo
//! and redo, each an undo step (keystrokes in one field merged into one).

use std::sync::Arc;
use std::time::Instant;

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
        let before = self.history_sensitive();
        if !self.doc.undo() {
            return;
        }
        self.after_history_step(before);
    }

    pub fn redo(&mut self) {
        self.last_text_edit = None;
        let before = self.history_sensitive();
        if !self.doc.redo() {
            return;
        }
        self.after_history_step(before);
    }

    /// What an undo or redo may change that needs more than a redraw: the narration and the
    /// scene.
    pub(super) fn history_sensitive(&self) -> (Option<String>, Option<String>) {
        let l = self.doc.lesson();
        (l.audio.clone(), l.scene.clone())
    }

    /// After undo or redo: the selections stay in range, a narration that changed plays and
    /// a scene that changed is loaded.
    pub(super) fn after_history_step(&mut self, before: (Option<String>, Option<String>)) {
        let (audio_before, scene_before) = before;
        if self.doc.lesson().scene != scene_before {
            self.attach_workbench();
        }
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
            Some(path) => self.set_sound(path),
            None => {
                self.clock.detach_audio();
                self.audio = None;
                self.sound_from = None;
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

    /// Selects a segment; the video moves to its start unless the playhead is inside it.
    pub fn select(&mut self, index: usize) {
        let Some(s) = self.doc.lesson().segments.get(index) else {
            return;
        };
        let (start, end) = (s.start_secs, s.end_secs);
        self.selected = Some(index);
        let t = self.clock.position_secs();
        if !(t >= start && t < end) {
            self.clock.seek(start);
        }
    }

    /// Where edge `edge` of segment `i` goes when it is put at `t` (on a frame): at least a
    /// frame from its other edge and not across its neighbours. A neighbour it already
    /// overlaps (EPIC's segments do) only keeps the order of the starts. None: no segment `i`.
    pub(crate) fn segment_edge_bound(&self, i: usize, edge: Edge, t: f64) -> Option<f64> {
        let segments = &self.doc.lesson().segments;
        let seg = segments.get(i)?;
        let frame = self.frame_step_secs();
        let duration = self.duration_secs();
        Some(match edge {
            Edge::End => {
                let next = segments.get(i + 1).map_or(duration, |n| {
                    if n.start_secs >= seg.end_secs - 1e-9 {
                        n.start_secs
                    } else {
                        duration
                    }
                });
                t.clamp(seg.start_secs + frame, next.max(seg.start_secs + frame))
            }
            Edge::Start => {
                let prev = match i.checked_sub(1).and_then(|p| segments.get(p)) {
                    Some(p) if p.end_secs <= seg.start_secs + 1e-9 => p.end_secs,
                    Some(p) => p.start_secs,
                    None => 0.0,
                };
                t.clamp(prev.min(seg.end_secs - frame), seg.end_secs - frame)
            }
        })
    }

    /// Moves an edge of the selected segment to `t` (within its bounds), one undo step.
    fn move_selected_edge(&mut self, edge: Edge, t: f64, label: &str) {
        let Some(i) = self.selected else {
            self.notices.info("select a segment first");
            return;
        };
        let Some(t) = self.segment_edge_bound(i, edge, self.snap(t)) else {
            return;
        };
        self.edit(label, |l| {
            let seg = &mut l.segments[i];
            match edge {
                Edge::Start => seg.start_secs = t,
                Edge::End => seg.end_secs = t,
            }
        });
    }

    /// The selected segment's start or end at the playhead.
    pub(super) fn edge_to_playhead(&mut self, edge: Edge) {
        let t = self.clock.position_secs();
        if let Some(s) = self.selected_segment() {
            let ok = match edge {
                Edge::Start => self.snap(t) < s.end_secs,
                Edge::End => self.snap(t) > s.start_secs,
            };
            if !ok {
                self.notices.info(match edge {
                    Edge::Start => "the playhead is after the segment's end: it cannot start there",
                    Edge::End => "the playhead is before the segment's start: it cannot end there",
                });
                return;
            }
        }
        let label = match edge {
            Edge::Start => "set segment start",
            Edge::End => "set segment end",
        };
        self.move_selected_edge(edge, t, label);
    }

    /// Moves the selected segment's start or end by whole frames.
    pub(super) fn nudge_edge(&mut self, edge: Edge, frames: i32) {
        let Some(s) = self.selected_segment() else {
            return;
        };
        let at = match edge {
            Edge::Start => s.start_secs,
            Edge::End => s.end_secs,
        };
        let t = at + f64::from(frames) * self.frame_step_secs();
        self.move_selected_edge(edge, t, "nudge segment edge");
    }

    /// A segment's start and end as typed: on frames, inside the video, the start before
    /// the end. The segments stay in the order of their starts (the selection follows).
    pub(super) fn set_segment_span(&mut self, segment: usize, start: f64, end: f64) {
        if segment >= self.doc.lesson().segments.len() {
            return;
        }
        let (start, end) = (self.snap(start), self.snap(end));
        if !(start.is_finite() && end.is_finite()) || end - start < self.frame_step_secs() * 0.5 {
            self.notices.info(format!(
                "a segment's end ({}) must come after its start ({})",
                super::clock::clock_text(end),
                super::clock::clock_text(start)
            ));
            return;
        }
        let mut moved_to = segment;
        self.edit("set segment times", |l| {
            let mut seg = l.segments.remove(segment);
            seg.start_secs = start;
            seg.end_secs = end;
            moved_to = l.segments.iter().filter(|s| s.start_secs <= start).count();
            l.segments.insert(moved_to, seg);
        });
        self.selected = Some(moved_to);
    }

    /// Plays the selected segment, once or looping; looping again stops.
    pub(super) fn play_segment(&mut self, looping: bool) {
        let Some(s) = self.selected_segment() else {
            self.notices.info("select a segment to play it");
            return;
        };
        let range = super::clock::PlayRange {
            start_secs: s.start_secs,
            end_secs: s.end_secs,
            looping,
        };
        if looping && self.clock.range().is_some_and(|r| r.looping) {
            self.clock.set_playing(false);
            return;
        }
        self.clock.play_range(range);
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

    /// Who this session's changes are signed with (the settings' `author`, else the login).
    pub fn author(&self) -> String {
        crate::settings::author_name(self.author.as_deref())
    }

    /// The name step changes are signed with when none is set in the preferences.
    pub fn login_name(&self) -> String {
        crate::settings::author_name(None)
    }

    /// Signs this person's step changes with `name` from now on, remembered in the settings
    /// file (`None` or blank: their login name).
    pub fn set_author(&mut self, name: Option<String>) {
        let name = crate::settings::author_setting(name.as_deref());
        if let Some(file) = self.options.settings_file.clone()
            && let Err(e) = crate::settings::Settings::set_author(&file, name.as_deref())
        {
            self.notices
                .error(format!("your name is not remembered: {e}"));
            return;
        }
        self.author = name;
        let remembered = if self.options.settings_file.is_some() {
            ""
        } else {
            " (for this session: there is no settings file)"
        };
        self.notices.info(format!(
            "the steps you change are signed '{}'{remembered}",
            self.author()
        ));
    }

    /// Sets the steps of a segment from the editor; a generated step that is changed
    /// becomes `edited` (the same step retyped, however it is spelled, changes nothing).
    pub fn set_step(&mut self, segment: usize, index: usize, text: String) {
        let unchanged = self
            .step_entry(segment, index)
            .is_none_or(|e| same_step(&self.vocab, &e.step, &text));
        if unchanged {
            return;
        }
        // A step changed into one of its alternatives is that alternative chosen.
        let alternative = self.step_entry(segment, index).and_then(|e| {
            e.alternatives
                .iter()
                .position(|a| same_step(&self.vocab, &a.step, &text))
        });
        if let Some(alternative) = alternative {
            return self.choose_alternative(segment, index, alternative);
        }
        let who = self.author();
        self.edit("edit step", |l| {
            if let Some(e) = l
                .segments
                .get_mut(segment)
                .and_then(|s| s.steps.get_mut(index))
            {
                e.step = text;
                if e.provenance == Provenance::Generated {
                    e.provenance = Provenance::Edited;
                }
                // The model's probability was of the step it wrote; its alternatives stay
                // on offer.
                e.confidence = None;
                *e = e.clone().stamped(Some(&who));
            }
        });
    }

    /// Step `index` of segment `segment`, if there is one.
    fn step_entry(&self, segment: usize, index: usize) -> Option<&StepEntry> {
        self.doc
            .lesson()
            .segments
            .get(segment)
            .and_then(|s| s.steps.get(index))
    }

    /// Puts alternative `alternative` of a step in its place (one undo step).
    pub fn choose_alternative(&mut self, segment: usize, index: usize, alternative: usize) {
        let who = self.author();
        let Some(chosen) = self
            .step_entry(segment, index)
            .and_then(|e| e.with_alternative(alternative, Some(&who)))
        else {
            return;
        };
        self.edit("choose an alternative", |l| {
            l.segments[segment].steps[index] = chosen;
        });
    }

    /// All the steps of a segment at once (typed). A step left as it was (the same step,
    /// however it is spelled) keeps its entry (provenance, model), wherever it moved; a new
    /// step in the place of a generated one that is no longer there is that step `edited`;
    /// the rest are `manual`.
    pub fn set_steps(&mut self, segment: usize, steps: Vec<String>) {
        let Some(old) = self
            .doc
            .lesson()
            .segments
            .get(segment)
            .map(|s| s.steps.clone())
        else {
            return;
        };
        let vocab = Arc::clone(&self.vocab);
        // Read once: each changed step is signed by the same person.
        let who = self.author();
        let canonical = |text: &str| canonical_step(&vocab, text);
        let old_keys: Vec<String> = old.iter().map(|e| canonical(&e.step)).collect();
        let mut used = vec![false; old.len()];
        // First the steps that stayed, then what took another's place.
        let mut entries: Vec<Option<StepEntry>> = steps
            .iter()
            .map(|text| {
                let key = canonical(text);
                let at = (0..old.len()).find(|&j| !used[j] && old_keys[j] == key)?;
                used[at] = true;
                Some(old[at].clone())
            })
            .collect();
        for (k, text) in steps.iter().enumerate() {
            if entries[k].is_some() {
                continue;
            }
            let text = text.trim().to_string();
            let replaced = old.get(k).filter(|e| {
                !used[k] && matches!(e.provenance, Provenance::Generated | Provenance::Edited)
            });
            let entry = match replaced {
                Some(e) => {
                    used[k] = true;
                    StepEntry::new(text, Provenance::Edited, e.model.clone())
                }
                None => StepEntry::new(text, Provenance::Manual, None),
            };
            entries[k] = Some(entry.stamped(Some(&who)));
        }
        let entries: Vec<StepEntry> = entries.into_iter().flatten().collect();
        if entries == old {
            return;
        }
        self.edit("edit steps", |l| l.segments[segment].steps = entries);
    }

    pub fn add_step(&mut self, segment: usize, text: &str) {
        let who = self.author();
        self.edit("add step", |l| {
            if let Some(s) = l.segments.get_mut(segment) {
                s.steps.push(
                    StepEntry::new(text.to_string(), Provenance::Manual, None).stamped(Some(&who)),
                );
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
                    // Selected without moving the video: the edge is what is being placed.
                    if i < self.doc.lesson().segments.len() {
                        self.selected = Some(i);
                    }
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
                        if let Some(t) = self.segment_edge_bound(i, edge, t)
                            && let Some(seg) = self.doc.lesson_mut_untracked().segments.get_mut(i)
                        {
                            match edge {
                                Edge::Start => seg.start_secs = t,
                                Edge::End => seg.end_secs = t,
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

/// A step as the vocabulary reads it, so `put  bowl` and `put bowl` are one step; text that
/// does not read as one step, with its spaces made single.
fn canonical_step(vocab: &crate::steps::Vocabulary, text: &str) -> String {
    match crate::steps::parse_steps(text, vocab) {
        Ok(parsed) if parsed.len() == 1 => parsed[0].to_string(),
        _ => text.split_whitespace().collect::<Vec<_>>().join(" "),
    }
}

/// Whether two texts are the same step.
fn same_step(vocab: &crate::steps::Vocabulary, a: &str, b: &str) -> bool {
    a == b || canonical_step(vocab, a) == canonical_step(vocab, b)
}
