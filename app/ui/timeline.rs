//! The timeline: the waveform, a time ruler, the segments with draggable edges, the playhead.

use egui::{Align2, Color32, FontId, Pos2, Rect, Sense, Stroke, Vec2};

use super::shared::{Outbox, clock_text};
use crate::session::clock::waveform_rate;
use crate::session::{Command, Edge, EdgeDrag, Session, Span};

const MINIMAP_H: f32 = 14.0;
const WAVE_H: f32 = 28.0;
const RULER_H: f32 = 18.0;
/// A lane of segments that do not overlap.
const ROW_H: f32 = 44.0;
/// A row when overlapping segments need more than one.
const STACKED_ROW_H: f32 = 24.0;
/// The most rows drawn; segments that need more share the last.
const MAX_ROWS: usize = 4;
/// The subtitle cue lane under the segments (teacher mode).
pub const CUE_LANE_H: f32 = 26.0;
const EDGE_GRAB_PX: f32 = 5.0;
/// A dragged edge this close to a cue's edge (or a cue's to a segment's) lands on it.
const SNAP_PX: f32 = 6.0;
/// The shortest stretch the timeline zooms to (seconds on screen).
pub const MIN_SPAN_SECS: f64 = 1.0;

/// The timeline's own state: the edge being dragged and the stretch of time on screen.
#[derive(Debug, Default)]
pub struct TimelineState {
    drag: Option<(Span, Edge)>,
    /// The stretch shown (left edge, seconds on screen); None: the whole video.
    view: Option<(f64, f64)>,
}

impl TimelineState {
    /// The stretch on screen, as (left edge, seconds on screen), inside `duration`.
    pub fn visible(&self, duration: f64) -> (f64, f64) {
        let duration = duration.max(MIN_SPAN_SECS);
        match self.view {
            Some((start, span)) if span < duration => (start.clamp(0.0, duration - span), span),
            _ => (0.0, duration),
        }
    }

    /// Whether the whole video is on screen.
    pub fn shows_all(&self, duration: f64) -> bool {
        self.visible(duration).1 >= duration.max(MIN_SPAN_SECS)
    }

    fn set(&mut self, start: f64, span: f64, duration: f64) {
        let duration = duration.max(MIN_SPAN_SECS);
        let span = span.clamp(MIN_SPAN_SECS, duration);
        self.view = if span >= duration {
            None
        } else {
            Some((start.clamp(0.0, duration - span), span))
        };
    }

    /// Zooms by `factor` (below 1: closer) keeping `anchor_secs` where it is on screen.
    pub fn zoom(&mut self, factor: f64, anchor_secs: f64, duration: f64) {
        if !(factor.is_finite() && factor > 0.0) {
            return;
        }
        let (start, span) = self.visible(duration);
        let anchor = anchor_secs.clamp(start, start + span);
        let new_span = (span * factor).clamp(MIN_SPAN_SECS, duration.max(MIN_SPAN_SECS));
        let at = (anchor - start) / span;
        self.set(anchor - at * new_span, new_span, duration);
    }

    /// Zooms in (twice as close) or out around the playhead, or the middle when the
    /// playhead is off screen.
    pub fn zoom_step(&mut self, closer: bool, playhead: f64, duration: f64) {
        let (start, span) = self.visible(duration);
        let anchor = if (start..=start + span).contains(&playhead) {
            playhead
        } else {
            start + span / 2.0
        };
        self.zoom(if closer { 0.5 } else { 2.0 }, anchor, duration);
    }

    /// Shows `start..end` with a little room on each side.
    pub fn fit(&mut self, start: f64, end: f64, duration: f64) {
        let len = (end - start).max(0.0);
        let margin = (len * 0.1).max(0.25);
        self.set(start - margin, len + 2.0 * margin, duration);
    }

    pub fn fit_all(&mut self) {
        self.view = None;
    }

    /// Moves the view by `secs` (positive: later).
    pub fn scroll(&mut self, secs: f64, duration: f64) {
        if let Some((start, span)) = self.view {
            self.set(start + secs, span, duration);
        }
    }

    /// While playing, turns the page when the playhead leaves the screen.
    pub fn follow(&mut self, playhead: f64, duration: f64) {
        let (start, span) = self.visible(duration);
        if self.view.is_some() && !(start..start + span).contains(&playhead) {
            self.set(playhead - span * 0.05, span, duration);
        }
    }
}

/// The row of each segment (in the order of their starts): the first row where it does not
/// overlap the row's last segment, at most [`MAX_ROWS`]. Returns the rows and how many.
pub fn segment_rows(spans: &[(f64, f64)]) -> (Vec<usize>, usize) {
    let mut ends: Vec<f64> = Vec::new();
    let rows = spans
        .iter()
        .map(|&(start, end)| {
            let row = match ends.iter().position(|&e| e <= start + 1e-9) {
                Some(r) => r,
                None if ends.len() < MAX_ROWS => {
                    ends.push(f64::NEG_INFINITY);
                    ends.len() - 1
                }
                None => MAX_ROWS - 1,
            };
            ends[row] = ends[row].max(end);
            row
        })
        .collect();
    let n = ends.len().max(1);
    (rows, n)
}

fn lane_height(rows: usize) -> f32 {
    if rows <= 1 {
        ROW_H
    } else {
        rows as f32 * STACKED_ROW_H
    }
}

fn segment_spans(session: &Session) -> Vec<(f64, f64)> {
    (session.doc.lesson().segments.iter())
        .map(|s| (s.start_secs, s.end_secs))
        .collect()
}

/// The height the timeline panel needs for the lesson (its rows of segments, the cues).
pub fn timeline_height(session: &Session, teacher_mode: bool) -> f32 {
    let (_, rows) = segment_rows(&segment_spans(session));
    let cue_h = if teacher_mode { CUE_LANE_H } else { 0.0 };
    42.0 + MINIMAP_H + WAVE_H + RULER_H + lane_height(rows) + cue_h
}

/// A "nice" ruler step for `secs_per_px`.
fn tick_step(secs_per_px: f64) -> f64 {
    let target = secs_per_px * 80.0;
    [
        0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 30.0, 60.0, 120.0, 300.0, 600.0,
    ]
    .into_iter()
    .find(|&s| s >= target)
    .unwrap_or(1200.0)
}

/// Seconds on screen as a person says it.
fn span_text(secs: f64) -> String {
    if secs < 90.0 {
        format!("{secs:.0} s")
    } else {
        format!("{:.0} min", secs / 60.0)
    }
}

/// The timeline: clicking or dragging on the waveform or the ruler seeks, a click on a
/// segment selects it, its edges drag; in teacher mode the cue lane below works alike.
/// Ctrl+wheel zooms around the pointer, the wheel scrolls, the minimap moves the view.
pub fn timeline_ui(
    session: &Session,
    teacher_mode: bool,
    state: &mut TimelineState,
    ui: &mut egui::Ui,
    out: &mut Outbox,
) {
    let duration = session.duration_secs();
    let playhead = session.clock.position_secs();
    ui.horizontal(|ui| {
        ui.strong("Timeline");
        if ui
            .button("➕ Add")
            .on_hover_text("Add a segment at the playhead (A)")
            .clicked()
        {
            out.push(Command::AddSegment);
        }
        if ui
            .button("✂ Split")
            .on_hover_text("Split the selected segment at the playhead (X)")
            .clicked()
        {
            out.push(Command::SplitSegment);
        }
        if ui
            .button("⛓ Merge")
            .on_hover_text("Merge the selected segment with the next (M)")
            .clicked()
        {
            out.push(Command::MergeSegment);
        }
        if ui
            .button("🗑 Delete")
            .on_hover_text("Delete the selected segment (Backspace)")
            .clicked()
        {
            out.push(Command::DeleteSegment);
        }
        ui.label(
            egui::RichText::new(crate::fsutil::counted(
                session.doc.lesson().segments.len(),
                "segment",
            ))
            .weak(),
        );
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
            if ui
                .button("Fit all")
                .on_hover_text("The whole video on screen (Shift+Z)")
                .clicked()
            {
                state.fit_all();
            }
            let selected = session
                .selected_segment()
                .map(|s| (s.start_secs, s.end_secs));
            if ui
                .add_enabled(selected.is_some(), egui::Button::new("Fit segment"))
                .on_hover_text("The selected segment on screen (Z)")
                .clicked()
                && let Some((a, b)) = selected
            {
                state.fit(a, b, duration);
            }
            if ui.button("🔍+").on_hover_text("Zoom in (+)").clicked() {
                state.zoom_step(true, playhead, duration);
            }
            if ui.button("🔍−").on_hover_text("Zoom out (-)").clicked() {
                state.zoom_step(false, playhead, duration);
            }
            ui.label(
                egui::RichText::new(format!(
                    "{} on screen",
                    span_text(state.visible(duration).1)
                ))
                .weak(),
            );
        });
    });
    if session.clock.playing {
        state.follow(playhead, duration);
    }
    let spans = segment_spans(session);
    let (rows, row_count) = segment_rows(&spans);
    let lane_h = lane_height(row_count);
    let width = ui.available_width();
    let cue_h = if teacher_mode { CUE_LANE_H } else { 0.0 };
    let (rect, _) = ui.allocate_exact_size(
        Vec2::new(width, MINIMAP_H + WAVE_H + RULER_H + lane_h + cue_h),
        Sense::hover(),
    );
    let painter = ui.painter_at(rect);
    let visuals = ui.visuals().clone();

    // The minimap: the whole video, the segments, the stretch on screen; a click or a
    // drag there moves the view.
    let minimap = Rect::from_min_size(rect.min, Vec2::new(width, MINIMAP_H));
    minimap_ui(session, state, ui, &painter, minimap, &spans, duration);

    let (view_start, view_span) = state.visible(duration);
    let body = Rect::from_min_max(Pos2::new(rect.left(), minimap.bottom()), rect.max);
    let to_x = |t: f64| body.left() + ((t - view_start) / view_span) as f32 * body.width();
    let to_t = move |x: f32| view_start + f64::from((x - body.left()) / body.width()) * view_span;

    // Ctrl+wheel zooms around the pointer; the wheel (either way) scrolls.
    if let Some(p) = ui.ctx().pointer_hover_pos().filter(|p| body.contains(*p)) {
        let (zoom, scroll) = ui.input(|i| (i.zoom_delta(), i.smooth_scroll_delta));
        if zoom != 1.0 {
            state.zoom(1.0 / f64::from(zoom), to_t(p.x), duration);
        }
        let along = if scroll.x != 0.0 { scroll.x } else { scroll.y };
        if along != 0.0 {
            state.scroll(
                -f64::from(along) * view_span / f64::from(width.max(1.0)),
                duration,
            );
        }
    }

    // The waveform and the ruler: clicking or dragging there seeks.
    let wave = Rect::from_min_size(body.min, Vec2::new(width, WAVE_H));
    let ruler = Rect::from_min_size(wave.left_bottom(), Vec2::new(width, RULER_H));
    let scrub = ui.interact(
        wave.union(ruler),
        egui::Id::unique("sous").with("scrub"),
        Sense::click_and_drag(),
    );
    if (scrub.clicked() || scrub.dragged())
        && let Some(p) = scrub.interact_pointer_pos()
    {
        out.push(Command::Seek(session.snap(to_t(p.x))));
    }
    painter.rect_filled(wave, 2.0, visuals.extreme_bg_color);
    if !session.waveform.is_empty() {
        let rate = waveform_rate();
        let mid = wave.center().y;
        let half = WAVE_H / 2.0 - 2.0;
        let color = visuals.widgets.inactive.fg_stroke.color.gamma_multiply(0.8);
        let px = width.max(1.0) as usize;
        let n = session.waveform.len();
        for i in 0..px {
            let t0 = view_start + view_span * i as f64 / px as f64;
            let t1 = view_start + view_span * (i + 1) as f64 / px as f64;
            let b0 = (t0 * rate) as usize;
            let b1 = ((t1 * rate) as usize).max(b0 + 1);
            let Some(buckets) = session.waveform.get(b0.min(n)..b1.min(n)) else {
                continue;
            };
            if buckets.is_empty() {
                continue;
            }
            let (lo, hi) = buckets.iter().fold((0.0f32, 0.0f32), |(lo, hi), [a, b]| {
                (lo.min(*a), hi.max(*b))
            });
            let x = rect.left() + i as f32 + 0.5;
            painter.line_segment(
                [
                    Pos2::new(x, mid - hi.min(1.0) * half),
                    Pos2::new(x, mid - lo.max(-1.0) * half),
                ],
                Stroke::new(1.0, color),
            );
        }
    } else {
        painter.text(
            wave.center(),
            Align2::CENTER_CENTER,
            "no audio",
            FontId::proportional(11.0),
            visuals.weak_text_color(),
        );
    }
    let step = tick_step(view_span / f64::from(width.max(1.0)));
    let mut t = (view_start / step).floor() * step;
    while t <= view_start + view_span + 1e-9 {
        if t >= view_start - 1e-9 {
            let x = to_x(t);
            painter.line_segment(
                [Pos2::new(x, ruler.top()), Pos2::new(x, ruler.top() + 5.0)],
                Stroke::new(1.0, visuals.weak_text_color()),
            );
            painter.text(
                Pos2::new(x + 2.0, ruler.top() + 4.0),
                Align2::LEFT_TOP,
                clock_text(t),
                FontId::monospace(9.5),
                visuals.weak_text_color(),
            );
        }
        t += step;
    }

    // The segments, overlapping ones in rows of their own.
    let lane = Rect::from_min_size(ruler.left_bottom(), Vec2::new(width, lane_h));
    painter.rect_filled(lane, 2.0, visuals.faint_bg_color);
    lane_response(ui, lane, "segment lane");
    let row_h = lane_h / row_count as f32;
    let cue_edges: Vec<f64> = session
        .doc
        .cues()
        .map(|t| {
            t.cues()
                .iter()
                .flat_map(|c| [c.start_secs, c.end_secs])
                .collect()
        })
        .unwrap_or_default();
    let seen = view_start..=view_start + view_span;
    for (i, seg) in session.doc.lesson().segments.iter().enumerate() {
        let (start, end) = (seg.start_secs, seg.end_secs);
        if end < *seen.start() || start > *seen.end() {
            continue;
        }
        let steps = seg.steps.len();
        let person = seg
            .steps
            .iter()
            .any(|e| e.provenance != crate::lesson::Provenance::Generated);
        let top = lane.top() + rows[i] as f32 * row_h;
        let r = Rect::from_min_max(
            Pos2::new(to_x(start), top + 3.0),
            Pos2::new(to_x(end).max(to_x(start) + 2.0), top + row_h - 3.0),
        );
        let selected = session.selected == Some(i);
        let body = ui.interact(
            r.intersect(lane),
            egui::Id::unique("sous").with(("segment", i)),
            Sense::click(),
        );
        if body.clicked() {
            out.push(Command::Select(i));
        }
        let fill = if selected {
            visuals.selection.bg_fill
        } else if person {
            Color32::from_rgb(70, 110, 90)
        } else {
            Color32::from_rgb(80, 90, 120)
        };
        painter.rect_filled(r, 3.0, fill);
        if selected {
            painter.rect_stroke(
                r,
                3.0,
                Stroke::new(2.0, visuals.selection.stroke.color),
                egui::StrokeKind::Inside,
            );
        }
        // The label stays on screen while the segment's start is scrolled off it.
        let shown = r.intersect(lane);
        if shown.width() > 24.0 {
            let label = if shown.width() > 70.0 {
                format!("{} · {}", i + 1, crate::fsutil::counted(steps, "step"))
            } else {
                format!("{}", i + 1)
            };
            painter.with_clip_rect(shown).text(
                shown.left_top() + Vec2::new(4.0, 3.0),
                Align2::LEFT_TOP,
                label,
                FontId::proportional(11.0),
                Color32::WHITE,
            );
        }
        body.on_hover_text(format!(
            "segment {}: {} to {} ({})",
            i + 1,
            clock_text(start),
            clock_text(end),
            crate::fsutil::counted(steps, "step")
        ));
        let edge_id = egui::Id::unique("sous").with(("edge", i));
        let snap = Snap {
            targets: &cue_edges,
            to_x: &to_x,
            to_t: &to_t,
        };
        edge_drags(
            ui,
            &painter,
            r,
            edge_id,
            Span::Segment(i),
            &snap,
            state,
            out,
        );
    }

    if teacher_mode {
        let cues = Rect::from_min_size(lane.left_bottom(), Vec2::new(width, CUE_LANE_H));
        let segment_edges: Vec<f64> = spans.iter().flat_map(|&(a, b)| [a, b]).collect();
        let snap = Snap {
            targets: &segment_edges,
            to_x: &to_x,
            to_t: &to_t,
        };
        cue_lane_ui(session, state, ui, &painter, cues, &snap, out);
    }

    // The playhead.
    if seen.contains(&playhead) {
        let x = to_x(playhead);
        painter.line_segment(
            [Pos2::new(x, body.top()), Pos2::new(x, rect.bottom())],
            Stroke::new(1.5, Color32::from_rgb(235, 80, 60)),
        );
    }
}

/// The whole video in one strip: the segments, the playhead and the stretch on screen. A
/// click or drag centres the view there.
fn minimap_ui(
    session: &Session,
    state: &mut TimelineState,
    ui: &mut egui::Ui,
    painter: &egui::Painter,
    strip: Rect,
    spans: &[(f64, f64)],
    duration: f64,
) {
    let visuals = ui.visuals();
    let to_x = |t: f64| strip.left() + (t / duration) as f32 * strip.width();
    painter.rect_filled(strip, 2.0, visuals.extreme_bg_color);
    for &(a, b) in spans {
        painter.rect_filled(
            Rect::from_min_max(
                Pos2::new(to_x(a), strip.top() + 4.0),
                Pos2::new(to_x(b).max(to_x(a) + 1.0), strip.bottom() - 4.0),
            ),
            0.0,
            Color32::from_rgb(80, 90, 120),
        );
    }
    if let Some((a, b)) = session.selected.and_then(|i| spans.get(i)).copied() {
        painter.rect_filled(
            Rect::from_min_max(
                Pos2::new(to_x(a), strip.top() + 2.0),
                Pos2::new(to_x(b).max(to_x(a) + 2.0), strip.bottom() - 2.0),
            ),
            0.0,
            visuals.selection.bg_fill,
        );
    }
    let (start, span) = state.visible(duration);
    let window = Rect::from_min_max(
        Pos2::new(to_x(start), strip.top()),
        Pos2::new(to_x(start + span), strip.bottom()),
    );
    painter.rect_stroke(
        window,
        2.0,
        Stroke::new(1.5, visuals.strong_text_color()),
        egui::StrokeKind::Inside,
    );
    let x = to_x(session.clock.position_secs());
    painter.line_segment(
        [Pos2::new(x, strip.top()), Pos2::new(x, strip.bottom())],
        Stroke::new(1.0, Color32::from_rgb(235, 80, 60)),
    );
    let r = ui
        .interact(
            strip,
            egui::Id::unique("sous").with("minimap"),
            Sense::click_and_drag(),
        )
        .on_hover_text("the whole video: click or drag to move the view");
    r.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Group, true, "minimap"));
    if (r.clicked() || r.dragged())
        && let Some(p) = r.interact_pointer_pos()
        && !state.shows_all(duration)
    {
        let t = f64::from((p.x - strip.left()) / strip.width()) * duration;
        state.set(t - span / 2.0, span, duration);
    }
}

/// How an edge being dragged finds its time: the pointer's x on screen, landing on a
/// target (another lane's edges) within [`SNAP_PX`].
struct Snap<'a> {
    targets: &'a [f64],
    to_x: &'a dyn Fn(f64) -> f32,
    to_t: &'a dyn Fn(f32) -> f64,
}

impl Snap<'_> {
    fn secs(&self, x: f32) -> f64 {
        self.targets
            .iter()
            .map(|&t| (t, ((self.to_x)(t) - x).abs()))
            .filter(|&(_, d)| d <= SNAP_PX)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or_else(|| (self.to_t)(x), |(t, _)| t)
    }
}

/// The subtitle cues: click selects one, its edges drag like segment edges.
fn cue_lane_ui(
    session: &Session,
    state: &mut TimelineState,
    ui: &mut egui::Ui,
    painter: &egui::Painter,
    lane: Rect,
    snap: &Snap,
    out: &mut Outbox,
) {
    let visuals = ui.visuals().clone();
    let to_x = snap.to_x;
    painter.rect_filled(lane, 2.0, visuals.extreme_bg_color);
    lane_response(ui, lane, "cue lane");
    let cues: Vec<(f64, f64, String)> = session
        .doc
        .cues()
        .map(|t| {
            t.cues()
                .iter()
                .map(|c| (c.start_secs, c.end_secs, c.text.clone()))
                .collect()
        })
        .unwrap_or_default();
    if cues.is_empty() {
        painter.text(
            lane.center(),
            Align2::CENTER_CENTER,
            "no subtitle cues: add one at the playhead (Teacher panel)",
            FontId::proportional(11.0),
            visuals.weak_text_color(),
        );
    }
    let seen = (snap.to_t)(lane.left())..=(snap.to_t)(lane.right());
    for (i, (start, end, text)) in cues.iter().enumerate() {
        if *end < *seen.start() || *start > *seen.end() {
            continue;
        }
        let r = Rect::from_min_max(
            Pos2::new(to_x(*start), lane.top() + 3.0),
            Pos2::new(to_x(*end).max(to_x(*start) + 2.0), lane.bottom() - 3.0),
        );
        let selected = session.teacher.selected_cue == Some(i);
        let body = ui.interact(
            r.intersect(lane),
            egui::Id::unique("sous").with(("cue", i)),
            Sense::click(),
        );
        if body.clicked() {
            out.push(Command::SelectCue(i));
        }
        let fill = if selected {
            visuals.selection.bg_fill
        } else {
            Color32::from_rgb(120, 95, 60)
        };
        painter.rect_filled(r, 3.0, fill);
        let one_line = text.split_whitespace().collect::<Vec<_>>().join(" ");
        let label = if one_line.is_empty() {
            "…"
        } else {
            one_line.as_str()
        };
        let galley = painter.layout_no_wrap(
            label.to_string(),
            FontId::proportional(10.5),
            Color32::WHITE,
        );
        let clip = painter.with_clip_rect(r.shrink(2.0));
        clip.galley(
            Pos2::new(r.left() + 4.0, r.center().y - galley.size().y / 2.0),
            galley,
            Color32::WHITE,
        );
        body.on_hover_text(format!(
            "cue {}: {} to {}: {label}",
            i + 1,
            clock_text(*start),
            clock_text(*end)
        ));
        let edge_id = egui::Id::unique("sous").with(("cue edge", i));
        edge_drags(ui, painter, r, edge_id, Span::Cue(i), snap, state, out);
    }
}

/// Gives a lane an accessible name, so that tests find where it is drawn.
fn lane_response(ui: &egui::Ui, lane: Rect, name: &str) {
    ui.interact(lane, egui::Id::unique("sous").with(name), Sense::hover())
        .widget_info(|| egui::WidgetInfo::labeled(egui::Role::Group, true, name));
}

/// The edges of the span drawn at `r` turned into drag commands.
#[allow(clippy::too_many_arguments)]
fn edge_drags(
    ui: &egui::Ui,
    painter: &egui::Painter,
    r: Rect,
    id: egui::Id,
    span: Span,
    snap: &Snap,
    state: &mut TimelineState,
    out: &mut Outbox,
) {
    for (end_edge, event) in edge_events_ui(ui, painter, r, id) {
        let edge = if end_edge { Edge::End } else { Edge::Start };
        match event {
            EdgeEvent::Started => {
                state.drag = Some((span, edge));
                out.push(Command::DragEdge(EdgeDrag::Begin { span, edge }));
            }
            EdgeEvent::Moved(x) if state.drag == Some((span, edge)) => {
                out.push(Command::DragEdge(EdgeDrag::Move {
                    span,
                    edge,
                    secs: snap.secs(x),
                }));
            }
            EdgeEvent::Moved(_) => {}
            EdgeEvent::Stopped => {
                state.drag = None;
                out.push(Command::DragEdge(EdgeDrag::End { span }));
            }
        }
    }
}

/// What one edge of a span did this frame.
enum EdgeEvent {
    Started,
    /// Dragged, with the pointer's x.
    Moved(f32),
    Stopped,
}

/// The two draggable edges of the span drawn at `r` (segments and cues alike): each edge's
/// events this frame in order, as (end edge, event). An edge is highlighted while it is
/// hovered or dragged.
fn edge_events_ui(
    ui: &egui::Ui,
    painter: &egui::Painter,
    r: Rect,
    id: egui::Id,
) -> Vec<(bool, EdgeEvent)> {
    let mut events = Vec::new();
    for (end_edge, x) in [(false, r.left()), (true, r.right())] {
        let grab = Rect::from_center_size(
            Pos2::new(x, r.center().y),
            Vec2::new(EDGE_GRAB_PX * 2.0, r.height()),
        );
        let edge = ui
            .interact(grab, id.with(end_edge), Sense::drag())
            .on_hover_cursor(egui::CursorIcon::ResizeHorizontal);
        if edge.drag_started() {
            events.push((end_edge, EdgeEvent::Started));
        }
        if edge.dragged()
            && let Some(p) = edge.interact_pointer_pos()
        {
            events.push((end_edge, EdgeEvent::Moved(p.x)));
        }
        if edge.drag_stopped() {
            events.push((end_edge, EdgeEvent::Stopped));
        }
        if edge.hovered() || edge.dragged() {
            painter.line_segment(
                [Pos2::new(x, r.top()), Pos2::new(x, r.bottom())],
                Stroke::new(3.0, ui.visuals().selection.stroke.color),
            );
        }
    }
    events
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlapping_segments_go_to_rows_of_their_own() {
        let (rows, n) = segment_rows(&[(0.0, 2.0), (1.0, 3.0), (2.0, 4.0), (2.5, 5.0)]);
        assert_eq!(rows, [0, 1, 0, 2]);
        assert_eq!(n, 3);
        let (rows, n) = segment_rows(&[(0.0, 1.0), (1.0, 2.0)]);
        assert_eq!((rows, n), (vec![0, 0], 1));
        let many: Vec<(f64, f64)> = (0..9).map(|i| (f64::from(i) * 0.1, 10.0)).collect();
        let (rows, n) = segment_rows(&many);
        assert_eq!(n, MAX_ROWS);
        assert!(rows.iter().all(|&r| r < MAX_ROWS));
        assert_eq!(segment_rows(&[]).1, 1);
    }

    #[test]
    fn the_view_zooms_around_its_anchor_scrolls_and_stays_inside_the_video() {
        let mut v = TimelineState::default();
        assert_eq!(v.visible(3600.0), (0.0, 3600.0));
        v.zoom(0.5, 900.0, 3600.0);
        let (start, span) = v.visible(3600.0);
        assert_eq!(span, 1800.0);
        assert!(
            (900.0 - start) / span - 0.25 < 1e-12,
            "the anchor stays put"
        );
        v.fit(100.0, 110.0, 3600.0);
        assert_eq!(v.visible(3600.0), (99.0, 12.0));
        v.scroll(-500.0, 3600.0);
        assert_eq!(v.visible(3600.0), (0.0, 12.0), "not before the start");
        v.scroll(1e9, 3600.0);
        assert_eq!(v.visible(3600.0), (3588.0, 12.0), "not after the end");
        v.zoom(1e-6, 3590.0, 3600.0);
        assert_eq!(v.visible(3600.0).1, MIN_SPAN_SECS);
        v.follow(10.0, 3600.0);
        assert!(
            (v.visible(3600.0).0 - 9.95).abs() < 1e-9,
            "the page turns to the playhead"
        );
        v.zoom(1e9, 0.0, 3600.0);
        assert!(v.shows_all(3600.0));
        v.zoom(f64::NAN, 0.0, 3600.0);
        assert!(v.shows_all(3600.0));
    }

    #[test]
    fn a_dragged_edge_lands_on_another_lanes_edge_within_a_few_pixels() {
        // 100 px a second.
        let to_x = |t: f64| (t * 100.0) as f32;
        let to_t = |x: f32| f64::from(x) / 100.0;
        let targets = [2.0, 5.0];
        let snap = Snap {
            targets: &targets,
            to_x: &to_x,
            to_t: &to_t,
        };
        assert_eq!(snap.secs(204.0), 2.0, "4 px from a cue's edge");
        assert!(
            (snap.secs(210.0) - 2.1).abs() < 1e-6,
            "10 px away: where it is"
        );
        assert_eq!(snap.secs(497.0), 5.0);
        let none = Snap {
            targets: &[],
            to_x: &to_x,
            to_t: &to_t,
        };
        assert!((none.secs(204.0) - 2.04).abs() < 1e-6);
    }

    #[test]
    fn ruler_steps_are_round_and_about_80_px_apart() {
        assert_eq!(tick_step(0.01), 1.0);
        assert_eq!(tick_step(0.1), 10.0);
        assert_eq!(tick_step(100.0), 1200.0);
    }
}
