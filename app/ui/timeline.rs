//! The timeline: the waveform, a time ruler, the segments with draggable edges, the playhead.

use egui::{Align2, Color32, FontId, Pos2, Rect, Sense, Stroke, Vec2};

use super::shared::{Outbox, clock_text};
use crate::session::clock::waveform_rate;
use crate::session::{Command, Edge, EdgeDrag, Session, Span};

const WAVE_H: f32 = 28.0;
const RULER_H: f32 = 18.0;
const LANE_H: f32 = 44.0;
/// The subtitle cue lane under the segments (teacher mode).
pub const CUE_LANE_H: f32 = 26.0;
const EDGE_GRAB_PX: f32 = 5.0;

/// The timeline's own state: the edge being dragged.
#[derive(Debug, Default)]
pub struct TimelineState {
    drag: Option<(Span, Edge)>,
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

/// The timeline: clicking or dragging on the waveform or the ruler seeks, a click on a
/// segment selects it, its edges drag; in teacher mode the cue lane below works alike.
pub fn timeline_ui(
    session: &Session,
    teacher_mode: bool,
    state: &mut TimelineState,
    ui: &mut egui::Ui,
    out: &mut Outbox,
) {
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
            .on_hover_text("Split the selected segment at the playhead")
            .clicked()
        {
            out.push(Command::SplitSegment);
        }
        if ui
            .button("⛓ Merge")
            .on_hover_text("Merge the selected segment with the next")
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
            egui::RichText::new(format!("{} segments", session.doc.lesson().segments.len())).weak(),
        );
    });
    let width = ui.available_width();
    let cue_h = if teacher_mode { CUE_LANE_H } else { 0.0 };
    let (rect, _) = ui.allocate_exact_size(
        Vec2::new(width, WAVE_H + RULER_H + LANE_H + cue_h),
        Sense::hover(),
    );
    let duration = session.duration_secs();
    let to_x = |t: f64| rect.left() + (t / duration) as f32 * rect.width();
    let to_t = move |x: f32| f64::from((x - rect.left()) / rect.width()) * duration;
    let painter = ui.painter_at(rect);
    let visuals = ui.visuals().clone();

    // The waveform and the ruler: clicking or dragging there seeks.
    let wave = Rect::from_min_size(rect.min, Vec2::new(width, WAVE_H));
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
        for i in 0..px {
            let t0 = duration * i as f64 / px as f64;
            let t1 = duration * (i + 1) as f64 / px as f64;
            let (b0, b1) = (
                (t0 * rate) as usize,
                ((t1 * rate) as usize).max((t0 * rate) as usize + 1),
            );
            let (lo, hi) = session
                .waveform
                .get(b0.min(session.waveform.len())..b1.min(session.waveform.len()))
                .unwrap_or(&[])
                .iter()
                .fold((0.0f32, 0.0f32), |(lo, hi), [a, b]| {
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
    let step = tick_step(duration / f64::from(width.max(1.0)));
    let mut t = 0.0;
    while t <= duration + 1e-9 {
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
        t += step;
    }

    // The segments.
    let lane = Rect::from_min_size(ruler.left_bottom(), Vec2::new(width, LANE_H));
    painter.rect_filled(lane, 2.0, visuals.faint_bg_color);
    lane_response(ui, lane, "segment lane");
    let segments: Vec<(f64, f64, usize, bool)> = session
        .doc
        .lesson()
        .segments
        .iter()
        .map(|s| {
            let person = s
                .steps
                .iter()
                .any(|e| e.provenance != crate::lesson::Provenance::Generated);
            (s.start_secs, s.end_secs, s.steps.len(), person)
        })
        .collect();
    for (i, &(start, end, steps, person)) in segments.iter().enumerate() {
        let r = Rect::from_min_max(
            Pos2::new(to_x(start), lane.top() + 3.0),
            Pos2::new(to_x(end).max(to_x(start) + 2.0), lane.bottom() - 3.0),
        );
        let selected = session.selected == Some(i);
        let body = ui.interact(
            r,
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
        painter.text(
            r.left_top() + Vec2::new(4.0, 3.0),
            Align2::LEFT_TOP,
            format!("{} · {steps} steps", i + 1),
            FontId::proportional(11.0),
            Color32::WHITE,
        );
        body.on_hover_text(format!(
            "segment {}: {} to {} ({steps} steps)",
            i + 1,
            clock_text(start),
            clock_text(end)
        ));
        let edge_id = egui::Id::unique("sous").with(("edge", i));
        edge_drags(
            ui,
            &painter,
            r,
            edge_id,
            Span::Segment(i),
            &to_t,
            state,
            out,
        );
    }

    if teacher_mode {
        let cues = Rect::from_min_size(lane.left_bottom(), Vec2::new(width, CUE_LANE_H));
        cue_lane_ui(session, state, ui, &painter, cues, duration, out);
    }

    // The playhead.
    let x = to_x(session.clock.position_secs());
    painter.line_segment(
        [Pos2::new(x, rect.top()), Pos2::new(x, rect.bottom())],
        Stroke::new(1.5, Color32::from_rgb(235, 80, 60)),
    );
}

/// The subtitle cues: click selects one, its edges drag like segment edges.
fn cue_lane_ui(
    session: &Session,
    state: &mut TimelineState,
    ui: &mut egui::Ui,
    painter: &egui::Painter,
    lane: Rect,
    duration: f64,
    out: &mut Outbox,
) {
    let visuals = ui.visuals().clone();
    let to_x = |t: f64| lane.left() + (t / duration) as f32 * lane.width();
    let to_t = move |x: f32| f64::from((x - lane.left()) / lane.width()) * duration;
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
    for (i, (start, end, text)) in cues.iter().enumerate() {
        let r = Rect::from_min_max(
            Pos2::new(to_x(*start), lane.top() + 3.0),
            Pos2::new(to_x(*end).max(to_x(*start) + 2.0), lane.bottom() - 3.0),
        );
        let selected = session.teacher.selected_cue == Some(i);
        let body = ui.interact(r, egui::Id::unique("sous").with(("cue", i)), Sense::click());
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
        edge_drags(ui, painter, r, edge_id, Span::Cue(i), &to_t, state, out);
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
    to_t: &dyn Fn(f32) -> f64,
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
                    secs: to_t(x),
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
    #[test]
    fn ruler_steps_are_round_and_about_80_px_apart() {
        assert_eq!(super::tick_step(0.01), 1.0);
        assert_eq!(super::tick_step(0.1), 10.0);
        assert_eq!(super::tick_step(100.0), 1200.0);
    }
}
