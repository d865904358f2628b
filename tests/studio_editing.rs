//! The studio for real work, driven through its UI with egui_kittest: the timeline zooms,
//! scrolls, follows the playhead and shows overlapping segments in rows; keys edit the
//! segments; steps are typed with completion; times are typed; files are dropped on the
//! window; closing with unsaved edits asks first; without a desktop file dialog the studio
//! shows its own.

mod common;

use common::kittest::{harness, settle, snapshot};

use std::path::{Path, PathBuf};

use egui::{Key, Modifiers, Pos2, Vec2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use sous::lesson::{Lesson, LoadedLesson, Provenance, Segment, StepEntry};
use sous::session::{Command, Session};
use sous::ui::{Closing, Pick, Picked, Studio, StudioApp};

fn session<'a>(h: &'a Harness<'static, StudioApp>) -> &'a Session {
    &h.state().studio.session
}

fn open(lesson: &Path) -> Harness<'static, StudioApp> {
    harness(Studio::new(common::studio_options(lesson, None)))
}

fn spans(h: &Harness<'static, StudioApp>) -> Vec<(f64, f64)> {
    (session(h).doc.lesson().segments.iter())
        .map(|s| (s.start_secs, s.end_secs))
        .collect()
}

fn step(text: &str) -> StepEntry {
    StepEntry::new(text.into(), Provenance::Manual, None)
}

/// A lesson of an hour: `n` segments of 4 s, one every 3600/n s, two steps each, in the
/// bundled kitchen.
fn long_lesson(dir: &Path, n: usize) -> PathBuf {
    let mut lesson = Lesson::new();
    // A title of its own: the status bar would show the temporary folder's random name.
    lesson.metadata.title = Some(format!("An hour of {n} segments"));
    let every = 3600.0 / n as f64;
    lesson.segments = (0..n)
        .map(|k| Segment {
            start_secs: k as f64 * every,
            end_secs: k as f64 * every + 4.0,
            steps: vec![step("take bowl"), step("put bowl top")],
            caption: None,
            subtitle: None,
        })
        .collect();
    let path = dir.join("lesson.json");
    LoadedLesson::new(path.clone(), lesson).save().unwrap();
    path
}

/// The x of time `t` on the segment lane as the timeline shows it now.
fn x_of(h: &Harness<'static, StudioApp>, t: f64) -> f32 {
    let lane = h.get_by_label("segment lane").rect();
    let (start, span) = h
        .state()
        .studio
        .timeline
        .visible(session(h).duration_secs());
    lane.left() + ((t - start) / span) as f32 * lane.width()
}

fn visible(h: &Harness<'static, StudioApp>) -> (f64, f64) {
    h.state()
        .studio
        .timeline
        .visible(session(h).duration_secs())
}

#[test]
fn the_timeline_zooms_scrolls_follows_the_playhead_and_its_minimap_moves_the_view() {
    let dir = tempfile::tempdir().unwrap();
    let lesson = long_lesson(dir.path(), 600);
    let mut h = open(&lesson);
    let duration = session(&h).duration_secs();
    assert!((duration - 3600.0).abs() < 6.0, "{duration}");
    assert_eq!(visible(&h), (0.0, duration), "the whole video at first");

    // + and - zoom around the playhead.
    h.state_mut().studio.session.apply(Command::Seek(1800.0));
    h.run_steps(1);
    h.key_press(Key::Plus);
    h.run_steps(1);
    let (start, span) = visible(&h);
    assert!((span - duration / 2.0).abs() < 1e-6, "{span}");
    assert!(start < 1800.0 && 1800.0 < start + span);
    h.key_press(Key::Minus);
    h.run_steps(1);
    assert_eq!(visible(&h).1, duration);

    // Z fits the selected segment, Shift+Z the whole video.
    h.state_mut().studio.session.apply(Command::Select(300));
    h.run_steps(1);
    h.key_press(Key::Z);
    h.run_steps(1);
    let (start, span) = visible(&h);
    let (a, b) = spans(&h)[300];
    assert!(
        start < a && b < start + span && span < 6.0,
        "{start} {span}"
    );
    h.key_press_modifiers(Modifiers::SHIFT, Key::Z);
    h.run_steps(1);
    assert_eq!(visible(&h).1, duration);

    // Ctrl+wheel zooms in around the pointer; the wheel scrolls.
    let lane = h.get_by_label("segment lane").rect();
    let at = Pos2::new(x_of(&h, 900.0), lane.center().y);
    h.hover_at(at);
    h.run_steps(1);
    for _ in 0..4 {
        h.event(egui::Event::MouseWheel {
            unit: egui::MouseWheelUnit::Line,
            delta: Vec2::new(0.0, 10.0),
            phase: egui::TouchPhase::Move,
            modifiers: Modifiers::COMMAND,
            source: egui::MouseWheelSource::Wheel,
        });
        h.run_steps(1);
    }
    h.run_steps(20);
    let (start, span) = visible(&h);
    assert!(span < duration / 4.0, "zoomed in: {span}");
    assert!(
        (x_of(&h, 900.0) - at.x).abs() < 3.0,
        "the time under the pointer stays there"
    );
    h.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Line,
        delta: Vec2::new(0.0, -5.0),
        phase: egui::TouchPhase::Move,
        modifiers: Modifiers::NONE,
        source: egui::MouseWheelSource::Wheel,
    });
    h.run_steps(20);
    let (scrolled, same_span) = visible(&h);
    assert!((same_span - span).abs() < 1e-6);
    assert!(scrolled > start, "scrolled later: {start} -> {scrolled}");

    // The minimap moves the view to where it is clicked.
    let minimap = h.get_by_label("minimap").rect();
    h.get_by_label("minimap").hover();
    h.run_steps(1);
    let p = Pos2::new(minimap.left() + minimap.width() * 0.75, minimap.center().y);
    h.drag_at(p);
    h.run_steps(1);
    h.drop_at(p);
    h.run_steps(1);
    let (start, span) = visible(&h);
    assert!(
        ((start + span / 2.0) - 0.75 * duration).abs() < duration * 0.01,
        "centred on the click: {start} {span}"
    );

    // While playing, the view turns the page when the playhead leaves it.
    h.state_mut().studio.timeline.fit(100.0, 110.0, duration);
    h.state_mut().studio.session.apply(Command::Seek(111.0));
    h.state_mut()
        .studio
        .session
        .apply(Command::SetPlaying(true));
    for _ in 0..30 {
        h.run_steps(1);
    }
    h.state_mut()
        .studio
        .session
        .apply(Command::SetPlaying(false));
    h.run_steps(1);
    let (start, span) = visible(&h);
    let t = session(&h).clock.position_secs();
    assert!(t > 111.0, "{t}");
    assert!(
        start <= t && t <= start + span,
        "the playhead is on screen: {t} in {start}+{span}"
    );

    // 10 s on screen, as a demonstrator works on an hour-long video.
    h.state_mut().studio.session.apply(Command::Select(301));
    let (a, _) = spans(&h)[301];
    h.state_mut().studio.session.apply(Command::Seek(a + 1.0));
    h.state_mut()
        .studio
        .timeline
        .fit(a - 3.0, a + 5.0, duration);
    settle(&mut h);
    assert!((visible(&h).1 - 10.0).abs() < 0.5, "{:?}", visible(&h));
    snapshot(&mut h, "studio_timeline_zoomed");
}

#[test]
fn overlapping_segments_are_drawn_in_rows_and_keep_their_order_when_edges_move() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lesson.json");
    let mut lesson = Lesson::new();
    lesson.segments = [(0.0, 4.0), (2.0, 6.0), (3.0, 8.0), (9.0, 10.0)]
        .into_iter()
        .map(|(a, b)| Segment {
            start_secs: a,
            end_secs: b,
            steps: vec![step("take bowl")],
            caption: None,
            subtitle: None,
        })
        .collect();
    LoadedLesson::new(path.clone(), lesson).save().unwrap();
    let mut h = open(&path);
    let lane = h.get_by_label("segment lane").rect();
    assert!(lane.height() >= 3.0 * 24.0 - 0.5, "three rows: {lane:?}");
    // Segment 3's start is dragged left; it overlaps segment 2, which only keeps the order.
    h.state_mut().studio.session.apply(Command::Select(2));
    h.run_steps(1);
    h.key_press_modifiers(Modifiers::ALT, Key::ArrowLeft);
    h.run_steps(1);
    assert!(
        (spans(&h)[2].0 - (3.0 - 1.0 / 30.0)).abs() < 1e-9,
        "{:?}",
        spans(&h)
    );
    for _ in 0..40 {
        h.state_mut().studio.session.apply(Command::NudgeEdge {
            edge: sous::session::Edge::Start,
            frames: -1,
        });
    }
    assert!(
        (spans(&h)[2].0 - 2.0).abs() < 1e-9,
        "stops at the start before it"
    );
}

#[test]
fn keys_split_merge_set_edges_nudge_play_and_loop_the_selected_segment_each_undoable() {
    let (_dir, lesson) = common::lesson_copy("cereal");
    let mut h = open(&lesson);
    let undo = |h: &mut Harness<'static, StudioApp>| {
        h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
        h.run_steps(1);
    };
    let original = spans(&h);
    // Selecting a segment moves the video to it.
    h.state_mut().studio.session.apply(Command::Seek(12.0));
    h.key_press(Key::Tab);
    h.run_steps(1);
    assert_eq!(session(&h).selected, Some(1));
    assert_eq!(session(&h).clock.position_secs(), 3.9);
    // X splits at the playhead, M merges back.
    h.state_mut().studio.session.apply(Command::Seek(5.0));
    h.key_press(Key::X);
    h.run_steps(1);
    assert_eq!(spans(&h)[1..3], [(3.9, 5.0), (5.0, 7.8)]);
    h.key_press(Key::M);
    h.run_steps(1);
    assert_eq!(spans(&h), original);
    undo(&mut h);
    assert_eq!(spans(&h).len(), 4, "the merge is undone");
    undo(&mut h);
    assert_eq!(spans(&h), original, "the split is undone");
    // I and O set the start and the end at the playhead (on a frame).
    h.state_mut().studio.session.apply(Command::Select(1));
    h.state_mut().studio.session.apply(Command::Seek(4.51));
    h.key_press(Key::I);
    h.run_steps(1);
    assert!((spans(&h)[1].0 - 4.5).abs() < 1e-9, "{:?}", spans(&h));
    h.state_mut().studio.session.apply(Command::Seek(7.0));
    h.key_press(Key::O);
    h.run_steps(1);
    assert!((spans(&h)[1].1 - 7.0).abs() < 1e-9);
    // A start after the end is refused, with a message.
    h.state_mut().studio.session.apply(Command::Seek(7.5));
    h.key_press(Key::I);
    h.run_steps(1);
    assert!((spans(&h)[1].0 - 4.5).abs() < 1e-9);
    assert!(
        session(&h)
            .notices
            .texts()
            .iter()
            .any(|m| m.contains("after the segment's end")),
        "{:?}",
        session(&h).notices.texts()
    );
    // Alt+arrows nudge the start, Alt+Shift+arrows the end, a frame a press.
    h.key_press_modifiers(Modifiers::ALT, Key::ArrowRight);
    h.run_steps(1);
    h.key_press_modifiers(Modifiers::ALT | Modifiers::SHIFT, Key::ArrowLeft);
    h.run_steps(1);
    let (a, b) = spans(&h)[1];
    assert!((a - (4.5 + 1.0 / 30.0)).abs() < 1e-9 && (b - (7.0 - 1.0 / 30.0)).abs() < 1e-9);
    for _ in 0..4 {
        undo(&mut h);
    }
    assert_eq!(spans(&h), original, "each edit was one undo step");
    // P plays the segment and stops at its end; Shift+P loops it.
    h.key_press(Key::P);
    h.run_steps(1);
    assert!(session(&h).clock.playing);
    for _ in 0..400 {
        h.run_steps(1);
        if !session(&h).clock.playing {
            break;
        }
    }
    assert!(!session(&h).clock.playing);
    assert!((session(&h).clock.position_secs() - 7.8).abs() < 1e-9);
    h.key_press_modifiers(Modifiers::SHIFT, Key::P);
    h.run_steps(1);
    let mut wrapped = false;
    let mut last = session(&h).clock.position_secs();
    for _ in 0..400 {
        h.run_steps(1);
        let t = session(&h).clock.position_secs();
        wrapped |= t < last;
        last = t;
        assert!((3.9..=7.8).contains(&t), "{t}");
    }
    assert!(wrapped && session(&h).clock.playing, "it loops");
    h.key_press_modifiers(Modifiers::SHIFT, Key::P);
    h.run_steps(1);
    assert!(!session(&h).clock.playing, "again stops");
    // The keys are in the F1 list.
    for k in ["X", "M", "I / O", "P", "Shift+P", "+ / -", "Z / Shift+Z"] {
        assert!(sous::ui::SHORTCUTS.iter().any(|(key, _)| *key == k), "{k}");
    }
}

#[test]
fn steps_are_typed_with_completion_of_verbs_and_nouns_and_errors_are_shown_inline() {
    let (_dir, lesson) = common::lesson_copy("cereal");
    let mut h = open(&lesson);
    h.state_mut().studio.session.apply(Command::Select(0));
    h.run_steps(1);
    let field = h.get_by_label("typed steps");
    assert_eq!(field.value().as_deref(), Some("take bowl, put bowl top"));
    field.click();
    h.run_steps(1);
    h.key_press_modifiers(Modifiers::COMMAND, Key::A);
    h.get_by_label("typed steps").type_text("pick");
    h.run_steps(2);
    // "pick" is a synonym of take: offered, and Tab accepts the class key.
    assert!(
        h.query_by_label_contains("pick · retrieve").is_some(),
        "the popup lists take, found by its synonym pick"
    );
    h.key_press(Key::Tab);
    h.run_steps(1);
    h.get_by_label("typed steps").type_text("bo");
    h.run_steps(2);
    h.key_press(Key::Enter);
    h.run_steps(1);
    h.get_by_label("typed steps").type_text(", pour mil");
    h.run_steps(2);
    h.key_press(Key::Tab);
    h.run_steps(1);
    h.get_by_label("typed steps").type_text("bowl");
    h.run_steps(2);
    assert_eq!(
        h.get_by_label("typed steps").value().as_deref(),
        Some("take bowl , pour milk bowl")
    );
    // Enter sets the steps: the first is unchanged and keeps its entry, the second is new.
    h.key_press(Key::Enter);
    h.run_steps(2);
    let steps: Vec<(String, Provenance)> = session(&h).doc.lesson().segments[0]
        .steps
        .iter()
        .map(|s| (s.step.clone(), s.provenance))
        .collect();
    assert_eq!(
        steps,
        [
            ("take bowl".to_string(), Provenance::Manual),
            ("pour milk bowl".to_string(), Provenance::Manual)
        ]
    );
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(1);
    assert_eq!(session(&h).doc.lesson().segments[0].steps.len(), 2);
    assert_eq!(
        session(&h).doc.lesson().segments[0].steps[1].step,
        "put bowl top"
    );
    // A word that is not in the vocabulary: said under the field, the steps stay.
    h.get_by_label("typed steps").click();
    h.run_steps(1);
    h.key_press_modifiers(Modifiers::COMMAND, Key::A);
    h.get_by_label("typed steps").type_text("pour milk zzzq");
    h.run_steps(1);
    h.key_press(Key::Enter);
    h.run_steps(2);
    assert!(
        h.query_by_label_contains("unknown noun 'zzzq'").is_some(),
        "the error is shown"
    );
    assert_eq!(
        session(&h).doc.lesson().segments[0].steps[1].step,
        "put bowl top"
    );
    assert_eq!(
        h.get_by_label("typed steps").value().as_deref(),
        Some("pour milk zzzq"),
        "the typed text is kept"
    );

    // The segment's times are typed too.
    h.get_by_label("segment end").click();
    h.run_steps(1);
    h.key_press_modifiers(Modifiers::COMMAND, Key::A);
    h.get_by_label("segment end").type_text("0:03.50");
    h.key_press(Key::Enter);
    h.run_steps(2);
    assert_eq!(spans(&h)[0], (0.0, 3.5));
    h.get_by_label("segment start").click();
    h.run_steps(1);
    h.key_press_modifiers(Modifiers::COMMAND, Key::A);
    h.get_by_label("segment start").type_text("soon");
    h.key_press(Key::Enter);
    h.run_steps(2);
    assert_eq!(spans(&h)[0], (0.0, 3.5));
    assert!(h.query_by_label_contains("`soon` is not a time").is_some());
}

/// A file dropped on the window, as egui-winit hands it over.
#[derive(Debug)]
struct Dropped(PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &Path {
        &self.0
    }
    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

#[test]
fn files_dropped_on_the_window_open_import_or_are_refused_by_name() {
    let (dir, lesson) = common::lesson_copy("cereal");
    let mut h = open(&lesson);
    let drop = |h: &mut Harness<'static, StudioApp>, path: &Path| {
        h.input_mut()
            .dropped_files
            .push(std::sync::Arc::new(Dropped(path.to_path_buf())));
        h.run_steps(2);
    };
    // Subtitles become the lesson's (undoable).
    let srt = dir.path().join("other.srt");
    std::fs::write(
        &srt,
        "1\n00:00:01,000 --> 00:00:02,000\nhello\n\n2\n00:00:03,000 --> 00:00:04,000\nagain\n",
    )
    .unwrap();
    drop(&mut h, &srt);
    let cues = session(&h).doc.cues().unwrap().cues().len();
    assert_eq!(cues, 2);
    assert!(
        session(&h)
            .doc
            .lesson()
            .subtitles
            .as_deref()
            .unwrap()
            .ends_with("other.srt")
    );
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(1);
    assert_eq!(
        session(&h).doc.lesson().subtitles.as_deref(),
        Some("subtitles.srt")
    );
    // A file that is none of the kinds: a message naming it.
    let odd = dir.path().join("notes.txt");
    std::fs::write(&odd, "x").unwrap();
    drop(&mut h, &odd);
    assert!(
        session(&h)
            .notices
            .texts()
            .iter()
            .any(|m| m.contains("notes.txt") && m.contains("drop a lesson")),
        "{:?}",
        session(&h).notices.texts()
    );
    // Broken subtitles: a message naming the file, the lesson's stay.
    let bad = dir.path().join("bad.srt");
    std::fs::write(&bad, "1\nnot a time\nhello\n").unwrap();
    drop(&mut h, &bad);
    assert!(
        session(&h)
            .notices
            .texts()
            .iter()
            .any(|m| m.contains("bad.srt"))
    );
    assert_eq!(
        session(&h).doc.lesson().subtitles.as_deref(),
        Some("subtitles.srt")
    );
    // Another lesson's folder opens it.
    let (_other_dir, other) = common::lesson_copy("coffee");
    drop(&mut h, &other);
    assert!(
        session(&h).doc.path().starts_with(&other),
        "{:?}",
        session(&h).doc.path()
    );
    // A video becomes a new lesson in a folder of its own, in the folder the user picks (the
    // test's picker picks none: nothing is made).
    let video = dir.path().join("clip.mp4");
    common::media::ffmpeg(&[
        "-f",
        "lavfi",
        "-i",
        "testsrc2=size=160x90:rate=30:duration=1",
        "-pix_fmt",
        "yuv420p",
        video.to_str().unwrap(),
    ]);
    let before = session(&h).doc.path().to_path_buf();
    h.state_mut().studio.picker = Box::new(|_, _| sous::ui::Picked::Cancelled);
    drop(&mut h, &video);
    assert_eq!(session(&h).doc.path(), before);
    let lessons = dir.path().join("lessons");
    std::fs::create_dir_all(&lessons).unwrap();
    let chosen = lessons.clone();
    h.state_mut().studio.picker = Box::new(move |pick, dir| {
        assert_eq!(pick, sous::ui::Pick::NewLessonFolder);
        // Offered beside the video.
        assert!(dir.join("clip.mp4").is_file(), "{}", dir.display());
        sous::ui::Picked::Chosen(chosen.clone())
    });
    drop(&mut h, &video);
    settle(&mut h);
    assert_eq!(session(&h).doc.path(), lessons.join("clip/lesson.json"));
    assert!(session(&h).video.is_some());
}

#[test]
fn closing_with_unsaved_edits_asks_to_save_discard_or_cancel() {
    let (_dir, lesson) = common::lesson_copy("cereal");
    let mut h = open(&lesson);
    let close = |h: &mut Harness<'static, StudioApp>| {
        h.input_mut()
            .viewports
            .entry(egui::ViewportId::ROOT)
            .or_default()
            .events
            .push(egui::ViewportEvent::Close);
        h.run_steps(2);
    };
    // Nothing to save: the window closes.
    close(&mut h);
    assert_eq!(h.state().studio.closing, Closing::No);
    assert!(
        h.query_by_label("Save the changes before closing?")
            .is_none()
    );
    // An edit: closing asks; Cancel keeps the window and the edit.
    h.state_mut().studio.session.apply(Command::Select(0));
    h.key_press(Key::Backspace);
    h.run_steps(1);
    close(&mut h);
    assert_eq!(h.state().studio.closing, Closing::Asking);
    h.get_by_label("Save the changes before closing?");
    h.get_by_label("Cancel").click();
    h.run_steps(2);
    assert_eq!(h.state().studio.closing, Closing::No);
    assert!(session(&h).doc.is_dirty());
    // Save writes the lesson, then closes.
    close(&mut h);
    h.get_by_label("Save").click();
    h.run_steps(2);
    assert_eq!(h.state().studio.closing, Closing::Approved);
    assert!(!session(&h).doc.is_dirty());
    let saved = LoadedLesson::load(&lesson).unwrap();
    assert_eq!(saved.lesson.segments.len(), 2);

    // Discard closes without saving and leaves no autosave to restore.
    let (_dir2, lesson2) = common::lesson_copy("cereal");
    let mut h = open(&lesson2);
    h.state_mut().studio.session.apply(Command::Select(0));
    h.key_press(Key::Backspace);
    h.run_steps(1);
    h.state_mut().studio.session.autosave_now();
    let autosave = lesson2.join("lesson.json.autosave");
    assert!(autosave.exists());
    close(&mut h);
    h.get_by_label("Discard").click();
    h.run_steps(2);
    assert_eq!(h.state().studio.closing, Closing::Discarded);
    assert!(!autosave.exists());
    assert_eq!(
        LoadedLesson::load(&lesson2).unwrap().lesson.segments.len(),
        3
    );
}

#[test]
fn without_a_desktop_file_dialog_the_studio_shows_its_own() {
    let (_dir, lesson) = common::lesson_copy("cereal");
    let mut studio = Studio::new(common::studio_options(&lesson, None));
    studio.picker = Box::new(|_, _| Picked::NoDialog);
    let mut h = harness(studio);
    h.get_by_label("File").click();
    h.run_steps(2);
    h.get_by_label("Open lesson…").click();
    h.run_steps(2);
    assert_eq!(
        h.state().studio.builtin_dialog_open(),
        Some(Pick::OpenLesson)
    );
    assert!(!h.state().studio.native_dialogs);
    assert!(
        session(&h)
            .notices
            .texts()
            .iter()
            .any(|m| m.contains("no file dialog")),
        "{:?}",
        session(&h).notices.texts()
    );
    h.get_by_label("Open");
    h.get_by_label("Cancel").click();
    h.run_steps(2);
    assert_eq!(h.state().studio.builtin_dialog_open(), None);
}

#[test]
fn the_scene_menu_chooses_the_bundled_kitchen_or_a_scene_file() {
    let (dir, lesson) = common::lesson_copy("cereal");
    let mut h = open(&lesson);
    assert_eq!(session(&h).doc.lesson().scene, None);
    let menu = |h: &mut Harness<'static, StudioApp>, item: &str| {
        h.get_by_label("Scene").click();
        h.run_steps(2);
        h.get_by_label(item).click();
        h.run_steps(2);
    };
    menu(&mut h, "The bundled kitchen");
    assert_eq!(
        session(&h).doc.lesson().scene.as_deref(),
        Some("sous:kitchen")
    );
    assert!(session(&h).workbench.is_some());
    // One undo step.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(1);
    assert_eq!(session(&h).doc.lesson().scene, None);
    // A scene file: named relative to the lesson, its objects where it puts them.
    let moved = lesson.join("scenes/moved.json");
    std::fs::create_dir_all(moved.parent().unwrap()).unwrap();
    let mut scene = common::moved_kitchen();
    scene["robot"]["urdf"] = "builtin".into();
    std::fs::write(&moved, scene.to_string()).unwrap();
    let answer = moved.clone();
    h.state_mut().studio.picker = Box::new(move |pick, _| {
        assert_eq!(pick, Pick::SceneFile);
        Picked::Chosen(answer.clone())
    });
    menu(&mut h, "Choose a scene file…");
    assert_eq!(
        session(&h).doc.lesson().scene.as_deref(),
        Some("scenes/moved.json")
    );
    let bowl = |h: &Harness<'static, StudioApp>| {
        session(h)
            .workbench
            .as_ref()
            .unwrap()
            .scene
            .object("bowl")
            .unwrap()
            .pose
            .xyz
    };
    let kitchen = sous::scene::Scene::load(
        &common::root().join("assets/scenes/kitchen.json"),
        &session(&h).vocab,
    )
    .unwrap();
    assert_ne!(bowl(&h), kitchen.object("bowl").unwrap().pose.xyz);
    // Saved and opened again, it is the lesson's scene.
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run_steps(1);
    let again = LoadedLesson::load(&lesson).unwrap();
    assert_eq!(
        again.scene_path().unwrap(),
        lesson.join("scenes/moved.json")
    );
    // A file that is no scene: a message naming it, the scene stays.
    let broken = dir.path().join("broken.json");
    std::fs::write(&broken, "{ not a scene").unwrap();
    let answer = broken.clone();
    h.state_mut().studio.picker = Box::new(move |_, _| Picked::Chosen(answer.clone()));
    menu(&mut h, "Choose a scene file…");
    assert_eq!(
        session(&h).doc.lesson().scene.as_deref(),
        Some("scenes/moved.json")
    );
    assert!(
        session(&h)
            .notices
            .texts()
            .iter()
            .any(|m| m.contains("cannot use the scene") && m.contains("broken.json")),
        "{:?}",
        session(&h).notices.texts()
    );
}

#[test]
fn quit_asks_about_unsaved_edits_and_about_names_the_version() {
    let (_dir, lesson) = common::lesson_copy("cereal");
    let mut h = open(&lesson);
    // An edit: Ctrl+Q asks, as closing the window does.
    h.state_mut().studio.session.apply(Command::Select(0));
    h.key_press(Key::Backspace);
    h.run_steps(1);
    h.key_press_modifiers(Modifiers::COMMAND, Key::Q);
    h.run_steps(2);
    assert_eq!(h.state().studio.closing, Closing::Asking);
    h.get_by_label("Save the changes before closing?");
    h.get_by_label("Cancel").click();
    h.run_steps(2);
    assert_eq!(h.state().studio.closing, Closing::No);
    // Saved, File > Quit closes at once.
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run_steps(1);
    h.get_by_label("File").click();
    h.run_steps(2);
    h.get_by_label("Quit  (Ctrl+Q)").click();
    h.run_steps(2);
    assert_eq!(h.state().studio.closing, Closing::Approved);
    // Help > About: the version and where the manual is.
    let mut h = open(&lesson);
    h.get_by_label("Help").click();
    h.run_steps(2);
    h.get_by_label("About sous").click();
    h.run_steps(2);
    h.get_by_label(&format!("sous {}", env!("CARGO_PKG_VERSION")));
    assert!(h.query_by_label_contains("man sous").is_some());
}

#[test]
fn an_unsure_step_is_marked_and_its_alternatives_take_its_place_in_one_click() {
    use sous::lesson::Alternative;
    let dir = tempfile::tempdir().unwrap();
    let alt = |step: &str, probability: f32| Alternative {
        step: step.into(),
        probability,
    };
    let generated =
        |text: &str| StepEntry::new(text.into(), Provenance::Generated, Some("sous-test".into()));
    let mut lesson = Lesson::new();
    lesson.metadata.title = Some("Unsure steps".into());
    lesson.segments = vec![Segment {
        start_secs: 0.0,
        end_secs: 4.0,
        steps: vec![
            generated("take bowl")
                .scored(0.31, vec![alt("put bowl", 0.28), alt("insert bowl", 0.12)]),
            generated("pour milk bowl").scored(0.9, vec![alt("pour milk cup", 0.04)]),
        ],
        caption: None,
        subtitle: None,
    }];
    let path = dir.path().join("lesson.json");
    LoadedLesson::new(path.clone(), lesson).save().unwrap();
    let mut h = open(&path);
    h.state_mut().studio.session.apply(Command::Select(0));
    h.run_steps(2);
    // No model with a chosen threshold here: the default, 0.5.
    assert_eq!(
        session(&h).unsure_below,
        sous::session::DEFAULT_UNSURE_BELOW
    );
    assert!(
        h.query_by_label("? 31 %").is_some(),
        "the unsure step is marked"
    );
    assert!(
        h.query_by_label("90 %").is_some(),
        "a sure step shows its probability"
    );
    assert!(
        h.query_by_label("pour milk cup · 4 %").is_none(),
        "a sure step's alternatives stay in its menu"
    );
    h.get_by_label("put bowl · 28 %").click();
    h.run_steps(2);
    let entry = &session(&h).doc.lesson().segments[0].steps[0];
    assert_eq!(entry.step, "put bowl");
    assert_eq!(entry.provenance, Provenance::Edited);
    assert_eq!(entry.confidence, Some(0.28));
    assert!(
        entry.by.is_some() && entry.at.is_some(),
        "who picked it, and when"
    );
    let offered: Vec<&str> = entry.alternatives.iter().map(|a| a.step.as_str()).collect();
    assert_eq!(offered, ["take bowl", "insert bowl"], "most probable first");
    // The step it replaced is one click away, and one undo step brings it back too.
    assert!(h.query_by_label("take bowl · 31 %").is_some());
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(2);
    let entry = &session(&h).doc.lesson().segments[0].steps[0];
    assert_eq!(
        (entry.step.as_str(), entry.provenance, entry.confidence),
        ("take bowl", Provenance::Generated, Some(0.31))
    );
    // Editing a step into an alternative is picking it; into anything else, the model's
    // probability goes (it was of the step the model wrote) and the alternatives stay.
    h.state_mut().studio.session.apply(Command::SetStep {
        segment: 0,
        index: 1,
        text: "pour milk cup".into(),
    });
    let entry = &session(&h).doc.lesson().segments[0].steps[1];
    assert_eq!(entry.confidence, Some(0.04));
    assert_eq!(entry.alternatives[0].step, "pour milk bowl");
    h.state_mut().studio.session.apply(Command::SetStep {
        segment: 0,
        index: 1,
        text: "pour milk glass".into(),
    });
    h.run_steps(2);
    let entry = &session(&h).doc.lesson().segments[0].steps[1];
    assert_eq!(entry.confidence, None);
    assert_eq!(
        entry.alternatives[0].step, "pour milk bowl",
        "still on offer"
    );
    assert!(h.query_by_label("? 4 %").is_none());
    settle(&mut h);
    snapshot(&mut h, "steps_unsure");
}

#[test]
fn the_name_in_the_preferences_signs_the_steps_a_person_changes() {
    let (dir, lesson) = common::lesson_copy("cereal");
    let settings = dir.path().join("config/settings.json");
    let options = sous::session::StudioOptions {
        settings_file: Some(settings.clone()),
        ..common::studio_options(&lesson, None)
    };
    let mut h = harness(Studio::new(options));
    assert_eq!(
        session(&h).author,
        None,
        "no name chosen yet: the login name"
    );
    h.get_by_label("Edit").click();
    h.run_steps(2);
    h.get_by_label("Preferences…").click();
    h.run_steps(2);
    h.get_by_label("your name").click();
    h.run_steps(1);
    h.get_by_label("your name").type_text("Ana Teacher");
    h.run_steps(1);
    h.get_by_label("Save").click();
    h.run_steps(2);
    assert_eq!(session(&h).author.as_deref(), Some("Ana Teacher"));
    assert!(h.query_by_label("your name").is_none(), "the window closed");
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&settings).unwrap()).unwrap();
    assert_eq!(saved["author"], "Ana Teacher");
    h.state_mut().studio.session.apply(Command::SetStep {
        segment: 0,
        index: 0,
        text: "take cup".into(),
    });
    let entry = &session(&h).doc.lesson().segments[0].steps[0];
    assert_eq!(entry.by.as_deref(), Some("Ana Teacher"));
    // The next studio reads it; an empty name is the login name again.
    let options = sous::session::StudioOptions {
        settings_file: Some(settings.clone()),
        ..common::studio_options(&lesson, None)
    };
    let mut h = harness(Studio::new(options));
    assert_eq!(session(&h).author.as_deref(), Some("Ana Teacher"));
    h.state_mut()
        .studio
        .session
        .apply(Command::SetAuthor(Some("  ".into())));
    h.run_steps(1);
    assert_eq!(session(&h).author, None);
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&settings).unwrap()).unwrap();
    assert!(saved["author"].is_null());
    // A settings file that cannot be read is not written over; the error says which.
    std::fs::write(&settings, "{ not json").unwrap();
    h.state_mut()
        .studio
        .session
        .apply(Command::SetAuthor(Some("Bo".into())));
    assert_eq!(session(&h).author, None);
    assert_eq!(std::fs::read_to_string(&settings).unwrap(), "{ not json");
    assert!(
        session(&h)
            .notices
            .texts()
            .iter()
            .any(|t| t.contains("settings.json: the settings file cannot be read")),
        "{:?}",
        session(&h).notices.texts()
    );
}

#[test]
fn a_lesson_that_cannot_be_opened_leaves_the_open_one_and_its_messages() {
    let (dir, lesson) = common::lesson_copy("cereal");
    let mut h = open(&lesson);
    h.state_mut()
        .studio
        .session
        .apply(Command::SetAuthor(Some("Ana".into())));
    let said = "the steps you change are signed 'Ana'";
    let shown = |h: &Harness<'static, StudioApp>| {
        session(h)
            .notices
            .items()
            .iter()
            .map(|n| n.text.clone())
            .collect::<Vec<_>>()
    };
    assert!(
        shown(&h).iter().any(|t| t.starts_with(said)),
        "{:?}",
        shown(&h)
    );
    let missing = dir.path().join("nowhere/lesson.json");
    h.state_mut()
        .studio
        .session
        .apply(Command::Open(missing.clone()));
    h.run_steps(1);
    let texts = shown(&h);
    assert!(texts.iter().any(|t| t.starts_with(said)), "{texts:?}");
    assert!(
        texts.iter().any(|t| t.contains("cannot open the lesson")),
        "{texts:?}"
    );
    assert_eq!(session(&h).doc.path(), lesson.join("lesson.json").as_path());
    // Another lesson opened: its own messages only.
    let (_other_dir, other) = common::lesson_copy("coffee");
    h.state_mut().studio.session.apply(Command::Open(other));
    h.run_steps(1);
    assert!(
        !shown(&h)
            .iter()
            .any(|t| t.starts_with(said) || t.contains("cannot open"))
    );
}
