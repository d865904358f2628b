//! How long the preview takes to answer an edit (`sous bench preview`): from the edit to the
//! first plan the preview can draw (the arm's motion, objects carried by the hand, no
//! physics), and to the verdict of the simulation, segment by segment: on a segment's first
//! visit (the segments before it not yet replayed) and after an edit on a visited one.

use std::time::{Duration, Instant};

use serde::Serialize;

use super::{Command, Session, StudioOptions};

/// One measurement, in milliseconds.
#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    /// The segment (from 1).
    pub segment: usize,
    /// `first visit` or `edit`.
    pub case: &'static str,
    /// To the first plan the preview draws.
    pub first_frame_ms: f64,
    /// To the simulation's verdict.
    pub verdict_ms: f64,
}

/// All of a run.
#[derive(Debug, Clone, Serialize)]
pub struct PreviewLatency {
    pub lesson: String,
    pub runs: Vec<Latency>,
}

/// Polls the session (as the studio's frames do) until the preview has a plan and a verdict;
/// the times from `start`.
fn wait_for_preview(
    s: &mut Session,
    start: Instant,
    limit: Duration,
) -> Result<(f64, f64), String> {
    let mut first = None;
    loop {
        s.begin_frame(0.0);
        s.end_frame();
        let r = &s.rehearsal;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        if first.is_none() && (r.plan.is_some() || r.plan_error.is_some()) {
            first = Some(ms);
        }
        if let Some(f) = first
            && !r.simulating
        {
            return Ok((f, ms));
        }
        if start.elapsed() > limit {
            return Err(format!(
                "the preview did not answer within {} s",
                limit.as_secs()
            ));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Measures the preview of every segment of `options.lesson` with steps: its first visit,
/// then an edit (its last step deleted and the deletion undone, so the steps are as before
/// and the start of the segment is known).
pub fn preview_latency(options: StudioOptions) -> Result<PreviewLatency, String> {
    let lesson = options.lesson.display().to_string();
    let mut s = Session::new(options);
    if let Some(e) = &s.open_error {
        return Err(e.clone());
    }
    if s.workbench.is_none() {
        return Err(format!("{lesson}: the lesson has no scene to preview in"));
    }
    let limit = Duration::from_secs(600);
    let mut runs = Vec::new();
    let n = s.doc.lesson().segments.len();
    for i in 0..n {
        if s.doc.lesson().segments[i].steps.is_empty() {
            continue;
        }
        let start = Instant::now();
        s.apply(Command::Select(i));
        let (first_frame_ms, verdict_ms) = wait_for_preview(&mut s, start, limit)?;
        runs.push(Latency {
            segment: i + 1,
            case: "first visit",
            first_frame_ms,
            verdict_ms,
        });
        let last = s.doc.lesson().segments[i].steps.len() - 1;
        s.apply(Command::DeleteStep {
            segment: i,
            index: last,
        });
        wait_for_preview(&mut s, Instant::now(), limit)?;
        let start = Instant::now();
        s.apply(Command::Undo);
        let (first_frame_ms, verdict_ms) = wait_for_preview(&mut s, start, limit)?;
        runs.push(Latency {
            segment: i + 1,
            case: "edit",
            first_frame_ms,
            verdict_ms,
        });
    }
    Ok(PreviewLatency { lesson, runs })
}
