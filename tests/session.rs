//! The studio's logic driven through `Session::apply(Command)`, with no window, no frame and
//! no GPU: edits and their undo steps, edge drags on frames, steps and their provenance,
//! the rehearsal in both scopes, files in and out, and bad input as messages.

mod common;

use std::path::Path;

use sous::lesson::{LoadedLesson, Provenance};
use sous::session::notices::Level;
use sous::session::rehearsal::Scope;
use sous::session::{Annotations, Command, Edge, EdgeDrag, Session, Span, StepsFormat};

fn session(lesson: &Path) -> Session {
    Session::new(common::studio_options(lesson, None))
}

fn spans(s: &Session) -> Vec<(f64, f64)> {
    s.doc
        .lesson()
        .segments
        .iter()
        .map(|g| (g.start_secs, g.end_secs))
        .collect()
}

fn steps(s: &Session, segment: usize) -> Vec<(String, Provenance)> {
    s.doc.lesson().segments[segment]
        .steps
        .iter()
        .map(|e| (e.step.clone(), e.provenance))
        .collect()
}

fn has_message(s: &Session, level: Level, text: &str) -> bool {
    s.notices
        .items()
        .iter()
        .any(|n| n.level == level && n.text.contains(text))
}

#[test]
fn segments_are_split_merged_deleted_added_and_each_edit_is_one_undo_step() {
    let (_dir, lesson) = common::lesson_copy("cereal");
    let mut s = session(&lesson);
    assert_eq!(spans(&s), [(0.0, 3.9), (3.9, 7.8), (7.8, 14.0)]);
    assert_eq!(s.selected, Some(0));
    for c in [
        Command::Select(1),
        Command::Seek(5.0),
        Command::SplitSegment,
    ] {
        s.apply(c);
    }
    assert_eq!(spans(&s), [(0.0, 3.9), (3.9, 5.0), (5.0, 7.8), (7.8, 14.0)]);
    assert!(
        steps(&s, 2).is_empty(),
        "the steps stay with the first part"
    );
    s.apply(Command::MergeSegment);
    assert_eq!(spans(&s), [(0.0, 3.9), (3.9, 7.8), (7.8, 14.0)]);
    assert_eq!(steps(&s, 1).len(), 3);
    s.apply(Command::DeleteSegment);
    assert_eq!(spans(&s), [(0.0, 3.9), (7.8, 14.0)]);
    // A segment in the gap at the playhead: at most 3 s, selected.
    s.apply(Command::Seek(4.0));
    s.apply(Command::AddSegment);
    assert_eq!(spans(&s), [(0.0, 3.9), (4.0, 7.0), (7.8, 14.0)]);
    assert_eq!(s.selected, Some(1));
    // Inside a segment there is no room: a message, no edit.
    s.apply(Command::Seek(1.0));
    s.apply(Command::AddSegment);
    assert_eq!(spans(&s).len(), 3);
    assert!(has_message(
        &s,
        Level::Info,
        "the playhead is inside segment 1"
    ));
    // Undo walks back one edit at a time, redo forward.
    for expected in [
        vec![(0.0, 3.9), (7.8, 14.0)],
        vec![(0.0, 3.9), (3.9, 7.8), (7.8, 14.0)],
        vec![(0.0, 3.9), (3.9, 5.0), (5.0, 7.8), (7.8, 14.0)],
        vec![(0.0, 3.9), (3.9, 7.8), (7.8, 14.0)],
    ] {
        s.apply(Command::Undo);
        assert_eq!(spans(&s), expected);
    }
    assert_eq!(s.doc.undo_label(), None);
    assert!(!s.doc.is_dirty());
    s.apply(Command::Redo);
    assert_eq!(spans(&s).len(), 4);
    assert!(s.doc.is_dirty());
}

#[test]
fn an_edge_drag_snaps_to_frames_stops_at_the_neighbour_and_is_one_undo_step() {
    let (_dir, lesson) = common::lesson_copy("cereal");
    let mut s = session(&lesson);
    let span = Span::Segment(0);
    s.apply(Command::Select(2));
    s.apply(Command::DragEdge(EdgeDrag::Begin {
        span,
        edge: Edge::End,
    }));
    assert_eq!(s.selected, Some(0), "dragging an edge selects its segment");
    for secs in [3.0, 3.2, 3.51] {
        s.apply(Command::DragEdge(EdgeDrag::Move {
            span,
            edge: Edge::End,
            secs,
        }));
    }
    let end = spans(&s)[0].1;
    assert!(
        (end - 3.5).abs() < 1e-9,
        "3.51 s is nearest frame 105: {end}"
    );
    assert!(
        ((end * 30.0).round() - end * 30.0).abs() < 1e-9,
        "on a frame: {end}"
    );
    // The end cannot pass the next segment's start, nor the start the end.
    s.apply(Command::DragEdge(EdgeDrag::Move {
        span,
        edge: Edge::End,
        secs: 9.0,
    }));
    assert_eq!(spans(&s)[0].1, 3.9);
    s.apply(Command::DragEdge(EdgeDrag::End { span }));
    s.apply(Command::DragEdge(EdgeDrag::Begin {
        span,
        edge: Edge::Start,
    }));
    s.apply(Command::DragEdge(EdgeDrag::Move {
        span,
        edge: Edge::Start,
        secs: 8.0,
    }));
    s.apply(Command::DragEdge(EdgeDrag::End { span }));
    let (start, end) = spans(&s)[0];
    assert!((end - start - 1.0 / 30.0).abs() < 1e-9, "{start} {end}");
    assert_eq!(s.doc.undo_label(), Some("move segment edge"));
    s.apply(Command::Undo);
    assert_eq!(spans(&s)[0], (0.0, 3.9));
    s.apply(Command::Undo);
    assert_eq!(spans(&s)[0], (0.0, 3.9));
    assert_eq!(s.doc.undo_label(), None, "one undo step per drag");
}

#[test]
fn steps_are_edited_added_moved_and_deleted_and_a_changed_generated_step_becomes_edited() {
    let (_dir, lesson) = common::lesson_copy("cereal");
    let mut s = session(&lesson);
    s.apply(Command::SetStep {
        segment: 2,
        index: 0,
        text: "take milk:oat".into(),
    });
    assert_eq!(
        steps(&s, 2)[0],
        ("take milk:oat".to_string(), Provenance::Edited)
    );
    // The same text again changes nothing.
    s.apply(Command::SetStep {
        segment: 2,
        index: 2,
        text: "put milk".into(),
    });
    assert_eq!(steps(&s, 2)[2].1, Provenance::Generated);
    s.apply(Command::AddStep {
        segment: 0,
        text: "wash bowl".into(),
    });
    assert_eq!(
        steps(&s, 0)[2],
        ("wash bowl".to_string(), Provenance::Manual)
    );
    s.apply(Command::MoveStep {
        segment: 0,
        from: 2,
        to: 0,
    });
    let order: Vec<String> = steps(&s, 0).into_iter().map(|e| e.0).collect();
    assert_eq!(order, ["wash bowl", "take bowl", "put bowl top"]);
    s.apply(Command::DeleteStep {
        segment: 0,
        index: 1,
    });
    assert_eq!(steps(&s, 0).len(), 2);
    // Out of range: nothing happens, nothing panics.
    s.apply(Command::DeleteStep {
        segment: 9,
        index: 0,
    });
    s.apply(Command::MoveStep {
        segment: 0,
        from: 7,
        to: 0,
    });
    assert_eq!(steps(&s, 0).len(), 2);
    // Keystrokes in the caption are one undo step.
    for caption in ["p", "po", "pou", "pour"] {
        s.apply(Command::SetCaption {
            segment: 1,
            caption: Some(caption.into()),
        });
    }
    assert_eq!(s.doc.lesson().segments[1].caption.as_deref(), Some("pour"));
    s.apply(Command::Undo);
    assert_eq!(
        s.doc.lesson().segments[1].caption.as_deref(),
        Some("pour cereal into the bowl")
    );
}

#[test]
fn the_rehearsal_plans_and_simulates_the_selected_segment_then_the_whole_lesson() {
    let (_dir, lesson) = common::lesson_copy("cereal");
    let mut s = session(&lesson);
    assert!(s.workbench.is_some(), "{:?}", s.notices.items());
    s.wait_background();
    let plan = s.rehearsal.plan.as_ref().expect("segment 1 is planned");
    assert_eq!(plan.steps.len(), 2);
    assert!(s.rehearsal.sim.is_some(), "and simulated");
    s.apply(Command::SetScope(Scope::Lesson));
    s.wait_background();
    assert_eq!(s.rehearsal.plan.as_ref().unwrap().steps.len(), 8);
    assert_eq!(s.rehearsal.lights().len(), 8);
    // The preview's clock: play, run to the end, stop there.
    s.apply(Command::TogglePreviewPlaying);
    let end = s.rehearsal.duration_secs();
    s.begin_frame(0.1);
    assert!(s.rehearsal.time_secs > 0.0);
    s.apply(Command::PreviewSpeed(2.0));
    for _ in 0..(end / 0.2) as usize + 2 {
        s.begin_frame(0.1);
    }
    assert!(!s.rehearsal.playing);
    assert_eq!(s.rehearsal.time_secs, end);
}

#[test]
fn steps_are_exported_the_lesson_saved_and_bad_files_become_messages() {
    let (dir, lesson) = common::lesson_copy("cereal");
    let mut s = session(&lesson);
    let json = dir.path().join("steps.json");
    s.apply(Command::ExportSteps(json.clone(), StepsFormat::Json));
    let exported: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(
        exported.to_string().contains("pour cereal bowl"),
        "{exported}"
    );
    // An import that is not a CSV: a message naming the file, the lesson unchanged.
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "not,an,epic\nfile\n").unwrap();
    s.apply(Command::Import(bad.clone(), Annotations::EpicCsv));
    assert!(has_message(&s, Level::Error, "cannot import"));
    assert!(has_message(&s, Level::Error, &bad.display().to_string()));
    assert_eq!(spans(&s).len(), 3);
    // Save writes the edits; the file reads back.
    s.apply(Command::AddStep {
        segment: 0,
        text: "wash bowl".into(),
    });
    s.apply(Command::Save);
    assert!(!s.doc.is_dirty());
    let saved = LoadedLesson::load(&lesson).unwrap();
    assert_eq!(saved.lesson.segments[0].steps.len(), 3);
    // A lesson that is not there: the message, and the lesson open before stays.
    s.apply(Command::Open(dir.path().join("missing")));
    assert!(has_message(&s, Level::Error, "cannot open the lesson"));
    assert!(s.open_error.is_some());
    assert_eq!(spans(&s).len(), 3);
    // Generate without a model: a warning, no job.
    s.apply(Command::Generate {
        segment: None,
        streams: Default::default(),
    });
    assert!(s.generation.is_none());
    assert!(has_message(&s, Level::Warning, "no model"));
}

#[test]
fn typed_steps_keep_the_entries_that_stay_and_mark_what_changed() {
    let (_dir, lesson) = common::lesson_copy("cereal");
    let mut s = session(&lesson);
    // Segment 3: take milk (generated), pour milk bowl (edited), put milk (generated).
    s.apply(Command::SetSteps {
        segment: 2,
        steps: vec![
            "pour milk bowl".into(),
            "take milk".into(),
            "put milk top".into(),
            "wash bowl".into(),
        ],
    });
    assert_eq!(
        steps(&s, 2),
        [
            ("pour milk bowl".to_string(), Provenance::Edited),
            ("take milk".to_string(), Provenance::Generated),
            ("put milk top".to_string(), Provenance::Edited),
            ("wash bowl".to_string(), Provenance::Manual),
        ],
        "reordered steps keep their entries; a generated step changed in place is edited"
    );
    assert_eq!(s.doc.undo_label(), Some("edit steps"));
    s.apply(Command::Undo);
    assert_eq!(steps(&s, 2).len(), 3);
    // The same steps again change nothing and leave no undo step.
    let same: Vec<String> = steps(&s, 2).into_iter().map(|(t, _)| t).collect();
    let before = s.doc.undo_label().map(str::to_string);
    s.apply(Command::SetSteps {
        segment: 2,
        steps: same,
    });
    assert_eq!(s.doc.undo_label().map(str::to_string), before);
    // Retyped with other spaces, a generated step is the same step: still generated.
    s.apply(Command::SetSteps {
        segment: 2,
        steps: vec![
            "take  milk".into(),
            "pour milk bowl".into(),
            "put milk".into(),
        ],
    });
    assert_eq!(s.doc.undo_label().map(str::to_string), before);
    s.apply(Command::SetStep {
        segment: 2,
        index: 0,
        text: " take milk".into(),
    });
    assert_eq!(steps(&s, 2)[0].1, Provenance::Generated);
    assert_eq!(s.doc.undo_label().map(str::to_string), before);
    // A step typed before the others is the person's: the ones that moved keep theirs.
    s.apply(Command::SetSteps {
        segment: 2,
        steps: vec![
            "take cereal".into(),
            "take milk".into(),
            "pour milk bowl".into(),
            "put milk".into(),
        ],
    });
    assert_eq!(
        steps(&s, 2),
        [
            ("take cereal".to_string(), Provenance::Manual),
            ("take milk".to_string(), Provenance::Generated),
            ("pour milk bowl".to_string(), Provenance::Edited),
            ("put milk".to_string(), Provenance::Generated),
        ]
    );
    // Who changed a step and when: the person's new step is signed, the steps that stayed
    // are as they were (a generated step, never touched, has no signature).
    let entries = &s.doc.lesson().segments[2].steps;
    let login = ["USER", "LOGNAME", "USERNAME"]
        .iter()
        .find_map(|k| std::env::var(k).ok().filter(|v| !v.trim().is_empty()))
        .unwrap_or_else(|| "unknown".into());
    assert_eq!(entries[0].by.as_deref(), Some(login.as_str()));
    let at = entries[0].at.as_deref().unwrap();
    assert!(
        chrono::DateTime::parse_from_rfc3339(at).is_ok() && at.ends_with('Z'),
        "{at}"
    );
    assert_eq!(
        (entries[1].by.as_deref(), entries[1].at.as_deref()),
        (None, None)
    );
    // Saved, the lesson is of the format that holds them; the test lesson was of the one
    // before, which still loads.
    let before = std::fs::read_to_string(lesson.join("lesson.json")).unwrap();
    assert!(before.contains("\"sous.lesson/1\""));
    s.apply(Command::Save);
    let saved = std::fs::read_to_string(lesson.join("lesson.json")).unwrap();
    assert!(
        saved.contains(&format!("\"format\": \"{}\"", sous::lesson::LESSON_FORMAT)),
        "{saved}"
    );
    let again = LoadedLesson::load(&lesson).unwrap();
    assert_eq!(
        again.lesson.segments[2].steps[0].by.as_deref(),
        Some(login.as_str())
    );
}

#[test]
fn typed_segment_times_land_on_frames_keep_the_order_and_refuse_an_end_before_the_start() {
    let (_dir, lesson) = common::lesson_copy("cereal");
    let mut s = session(&lesson);
    s.apply(Command::SetSegmentSpan {
        segment: 0,
        start: 8.01,
        end: 9.0,
    });
    assert_eq!(spans(&s), [(3.9, 7.8), (7.8, 14.0), (8.0, 9.0)]);
    assert_eq!(s.selected, Some(2), "the selection follows the segment");
    s.apply(Command::SetSegmentSpan {
        segment: 2,
        start: 9.0,
        end: 8.0,
    });
    assert_eq!(spans(&s)[2], (8.0, 9.0));
    assert!(has_message(&s, Level::Info, "must come after its start"));
    s.apply(Command::Undo);
    assert_eq!(spans(&s), [(0.0, 3.9), (3.9, 7.8), (7.8, 14.0)]);
}

#[test]
fn dropped_files_are_taken_by_what_they_are() {
    use sous::session::files::{Dropped, dropped_kind};
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let youcook = write("youcookii_annotations.json", "{ \"database\": {} }");
    let lesson = write("my.lesson.json", "{ \"format\": \"sous.lesson/1\" }");
    assert_eq!(
        dropped_kind(&youcook),
        Some(Dropped::Annotations(Annotations::YouCookJson))
    );
    assert_eq!(dropped_kind(&lesson), Some(Dropped::Lesson));
    assert_eq!(
        dropped_kind(&write("a.CSV", "")),
        Some(Dropped::Annotations(Annotations::EpicCsv))
    );
    assert_eq!(dropped_kind(&write("a.vtt", "")), Some(Dropped::Subtitles));
    assert_eq!(dropped_kind(&write("a.MKV", "")), Some(Dropped::Video));
    assert_eq!(dropped_kind(&write("a.txt", "")), None);
    assert_eq!(
        dropped_kind(dir.path()),
        None,
        "a folder without lesson.json"
    );
    std::fs::write(dir.path().join("lesson.json"), "{}").unwrap();
    assert_eq!(dropped_kind(dir.path()), Some(Dropped::Lesson));
}

#[test]
fn the_plan_for_the_robot_is_the_whole_lessons_unless_a_segment_is_picked() {
    let dir = tempfile::tempdir().unwrap();
    let lesson = dir.path().join("cereal");
    common::copy_dir(&common::root().join("assets/lessons/cereal"), &lesson);
    let mut s = session(&lesson);
    s.apply(Command::Select(0));
    s.wait_background();
    let whole = dir.path().join("whole");
    let one = dir.path().join("one");
    s.apply(Command::ExportPlan(
        whole.clone(),
        sous::session::PlanFormat::Robot,
    ));
    s.apply(Command::ExportPlan(
        one.clone(),
        sous::session::PlanFormat::RobotSegment,
    ));
    let seconds = |dir: &Path| {
        let v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("joint_trajectory.json")).unwrap(),
        )
        .unwrap();
        v["message"]["points"].as_array().unwrap().last().unwrap()["time_from_start"]["sec"]
            .as_i64()
            .unwrap()
    };
    // The cereal lesson's three segments, about 46 s; its first segment, the bowl, 5-10 s.
    assert!(seconds(&whole) > 40, "{}", seconds(&whole));
    assert!(seconds(&one) < 15, "{}", seconds(&one));
    assert!(has_message(&s, Level::Info, "the plan of the whole lesson"));
    assert!(has_message(&s, Level::Info, "the plan of segment 1 of 3"));
    // The segment's export asks for the segment's preview.
    s.apply(Command::SetScope(Scope::Lesson));
    s.apply(Command::ExportPlan(
        dir.path().join("none"),
        sous::session::PlanFormat::RobotSegment,
    ));
    assert!(has_message(
        &s,
        Level::Error,
        "there is no segment plan to export"
    ));
}

#[test]
fn the_preview_latency_bench_times_a_first_visit_and_an_edit_of_each_segment() {
    let dir = tempfile::tempdir().unwrap();
    let lesson = dir.path().join("cereal");
    common::copy_dir(&common::root().join("assets/lessons/cereal"), &lesson);
    // The first two segments: put the bowl, pour the cereal.
    let mut loaded = LoadedLesson::load(&lesson).unwrap();
    loaded.lesson.segments.truncate(2);
    loaded.save().unwrap();
    let report =
        sous::session::latency::preview_latency(common::studio_options(&lesson, None)).unwrap();
    let cases: Vec<(usize, &str)> = report.runs.iter().map(|r| (r.segment, r.case)).collect();
    assert_eq!(
        cases,
        [
            (1, "first visit"),
            (1, "edit"),
            (2, "first visit"),
            (2, "edit")
        ]
    );
    for r in &report.runs {
        assert!(r.first_frame_ms <= r.verdict_ms, "{r:?}");
    }
}
