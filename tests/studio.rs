//! The studio driven through its UI with egui_kittest: open a lesson, select segments, edit
//! steps, undo and redo, generate with a model, play and scrub the preview, edit the timeline,
//! autosave and restore, import and export, bad input. Snapshots live in screenshots/.

mod common;

use common::kittest::{harness, settle, snapshot};

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use assert_cmd::cargo::cargo_bin_cmd;
use egui::{Key, Modifiers, Pos2, Vec2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use sous::lesson::{LoadedLesson, Provenance};
use sous::media::record::FakeMicrophone;
use sous::session::finetune::FineTuneOutcome;
use sous::session::job::Wait;
use sous::session::{Command, Session};
use sous::ui::{Pick, Studio, StudioApp, StudioOptions};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A copy of a test lesson in a temporary folder (edits and saves stay there).
fn sample_copy(name: &str) -> (tempfile::TempDir, PathBuf) {
    common::lesson_copy(name)
}

fn options(lesson: &Path, model: Option<PathBuf>) -> StudioOptions {
    common::studio_options(lesson, model)
}

fn s_video_none(h: &Harness<'static, StudioApp>) -> bool {
    studio(h).video.is_none() && h.state().studio.video.is_none()
}

fn studio<'a>(h: &'a Harness<'static, StudioApp>) -> &'a Session {
    &h.state().studio.session
}

fn steps_of(h: &Harness<'static, StudioApp>, segment: usize) -> Vec<(String, Provenance)> {
    studio(h).doc.lesson().segments[segment]
        .steps
        .iter()
        .map(|s| (s.step.clone(), s.provenance))
        .collect()
}

#[test]
fn the_sample_lesson_opens_with_its_segments_steps_and_the_arm_preview() {
    let (_dir, lesson) = sample_copy("cereal");
    let mut h = harness(Studio::new(options(&lesson, None)));
    let s = studio(&h);
    assert_eq!(s.doc.lesson().segments.len(), 3);
    assert_eq!(s.selected, Some(0));
    assert!(s.workbench.is_some(), "{:?}", s.notices.items());
    let plan = s
        .rehearsal
        .plan
        .as_ref()
        .expect("the first segment is planned");
    assert_eq!(plan.steps.len(), 2);
    assert!(s.rehearsal.sim.is_some(), "and simulated");
    h.get_by_label("Segment 1 of 3");
    // The verdict says what it is of, and why a step fails is under that step.
    let verdict = s
        .rehearsal
        .verdict(s.doc.lesson(), s.selected, 0, 1)
        .unwrap();
    assert_eq!(verdict.light, sous::session::rehearsal::Light::Failed);
    let why = verdict.reason.clone().unwrap();
    assert!(
        h.query_by_label_contains("segment 1 of 3 fails in simulation")
            .is_some()
    );
    assert!(
        h.query_by_label(&format!("✖ {why}")).is_some(),
        "the reason under 'put bowl top': {why}"
    );
    assert_eq!(
        s.rehearsal
            .verdict(s.doc.lesson(), s.selected, 0, 0)
            .unwrap()
            .light,
        sous::session::rehearsal::Light::Ok
    );
    assert!(s_video_none(&h));
    // The message about the missing model is dismissible.
    let before = studio(&h).notices.items().len();
    h.get_by_label(
        "No model loaded: Generate needs one (`sous studio --model DIR`, a `sous train` output)",
    );
    // The message's ✖ is the lowest on screen (the toasts are over the lower right of the
    // central area; the steps panel has its own at the top).
    h.get_all_by_label("✖")
        .max_by(|a, b| a.rect().bottom().total_cmp(&b.rect().bottom()))
        .unwrap()
        .click();
    h.run_steps(2);
    assert_eq!(studio(&h).notices.items().len(), before - 1);
    snapshot(&mut h, "studio_cereal");
}

#[test]
fn keys_select_segments_and_move_the_playhead() {
    let (_dir, lesson) = sample_copy("cereal");
    let mut h = harness(Studio::new(options(&lesson, None)));
    h.key_press(Key::Tab);
    h.run_steps(2);
    assert_eq!(studio(&h).selected, Some(1));
    assert!((studio(&h).clock.position_secs() - 3.9).abs() < 1e-9);
    h.key_press(Key::E);
    h.run_steps(1);
    assert!((studio(&h).clock.position_secs() - 7.8).abs() < 1e-9);
    h.key_press(Key::S);
    h.run_steps(1);
    assert!((studio(&h).clock.position_secs() - 3.9).abs() < 1e-9);
    h.key_press_modifiers(Modifiers::SHIFT, Key::Tab);
    h.run_steps(1);
    assert_eq!(studio(&h).selected, Some(0));
    // A frame forward and back (30 fps without a video), then play and pause.
    h.key_press(Key::ArrowRight);
    h.run_steps(1);
    assert!((studio(&h).clock.position_secs() - 1.0 / 30.0).abs() < 1e-9);
    h.key_press(Key::ArrowLeft);
    h.run_steps(1);
    assert!(studio(&h).clock.position_secs().abs() < 1e-9);
    h.key_press(Key::Space);
    h.run_steps(4);
    assert!(studio(&h).clock.playing);
    assert!(studio(&h).clock.position_secs() > 0.0);
    h.key_press(Key::L);
    h.run_steps(1);
    assert_eq!(studio(&h).clock.speed, 1.5);
    h.key_press(Key::K);
    h.run_steps(1);
    assert!(!studio(&h).clock.playing);
    // F1 shows every shortcut.
    h.key_press(Key::F1);
    h.run_steps(2);
    h.get_by_label("Keyboard shortcuts");
    for (k, _) in sous::ui::SHORTCUTS {
        // A key's letter may also be a label elsewhere (M, the manual-step badge).
        assert!(h.query_all_by_label(k).next().is_some(), "{k}");
    }
    snapshot(&mut h, "studio_help");
}

#[test]
fn a_step_is_edited_through_the_verb_picker_then_undone_and_redone() {
    let (_dir, lesson) = sample_copy("cereal");
    let mut h = harness(Studio::new(options(&lesson, None)));
    h.state_mut().studio.session.apply(Command::Select(2));
    settle(&mut h);
    assert_eq!(
        steps_of(&h, 2)[2],
        ("put milk".into(), Provenance::Generated)
    );
    // The third step's verb: open its picker, search by synonym, pick.
    h.get_by_label("verb put").click();
    h.run_steps(2);
    h.event(egui::Event::Text("rinse".into()));
    h.run_steps(2);
    h.get_by_label("wash  (rinse)").click();
    h.run_steps(2);
    assert_eq!(steps_of(&h, 2)[2], ("wash milk".into(), Provenance::Edited));
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(1);
    assert_eq!(
        steps_of(&h, 2)[2],
        ("put milk".into(), Provenance::Generated)
    );
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    h.run_steps(1);
    assert_eq!(steps_of(&h, 2)[2], ("wash milk".into(), Provenance::Edited));
    // Add, reorder and delete steps; each is one undo.
    h.get_by_label("➕ Add step").click();
    h.run_steps(1);
    assert_eq!(steps_of(&h, 2).len(), 4);
    assert_eq!(steps_of(&h, 2)[3].1, Provenance::Manual);
    h.get_all_by_label("⏶").nth(1).unwrap().click();
    h.run_steps(1);
    assert_eq!(steps_of(&h, 2)[0].0, "pour milk bowl");
    h.get_all_by_label("✖")
        .filter(|n| n.rect().left() > 950.0)
        .max_by(|a, b| a.rect().top().total_cmp(&b.rect().top()))
        .unwrap()
        .click();
    h.run_steps(1);
    assert_eq!(steps_of(&h, 2).len(), 3);
    for _ in 0..3 {
        h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
        h.run_steps(1);
    }
    assert_eq!(steps_of(&h, 2)[0].0, "take milk");
    assert_eq!(steps_of(&h, 2)[2].0, "wash milk");
    assert!(studio(&h).doc.is_dirty());
    settle(&mut h);
    snapshot(&mut h, "studio_step_edited");
    // Saving writes the lesson atomically; the autosave goes away.
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run_steps(1);
    assert!(!studio(&h).doc.is_dirty());
    let saved = LoadedLesson::load(&lesson).unwrap();
    assert_eq!(saved.lesson.segments[2].steps[2].step, "wash milk");
}

#[test]
fn steps_are_reordered_by_dragging_their_handle() {
    let (_dir, lesson) = sample_copy("cereal");
    let mut h = harness(Studio::new(options(&lesson, None)));
    h.state_mut().studio.session.apply(Command::Select(1));
    h.run_steps(2);
    let handles: Vec<Pos2> = h.get_all_by_label("☰").map(|n| n.rect().center()).collect();
    assert_eq!(handles.len(), 3);
    h.drag_at(handles[0]);
    h.run_steps(1);
    h.hover_at(handles[2] + Vec2::new(60.0, 0.0));
    h.run_steps(1);
    h.drop_at(handles[2] + Vec2::new(60.0, 0.0));
    h.run_steps(2);
    let order: Vec<String> = steps_of(&h, 1).into_iter().map(|s| s.0).collect();
    assert_eq!(order, ["pour cereal bowl", "put cereal", "take cereal"]);
}

#[test]
fn segments_are_added_split_merged_deleted_and_their_edges_dragged_on_frames() {
    let (_dir, lesson) = sample_copy("cereal");
    let mut h = harness(Studio::new(options(&lesson, None)));
    // Split the second segment at 5 s, merge it back, delete it.
    h.state_mut().studio.session.apply(Command::Select(1));
    h.state_mut().studio.session.clock.seek(5.0);
    h.get_by_label("✂ Split").click();
    h.run_steps(1);
    let segs = |h: &Harness<'static, StudioApp>| -> Vec<(f64, f64)> {
        studio(h)
            .doc
            .lesson()
            .segments
            .iter()
            .map(|s| (s.start_secs, s.end_secs))
            .collect()
    };
    assert_eq!(segs(&h), [(0.0, 3.9), (3.9, 5.0), (5.0, 7.8), (7.8, 14.0)]);
    h.get_by_label("⛓ Merge").click();
    h.run_steps(1);
    assert_eq!(segs(&h), [(0.0, 3.9), (3.9, 7.8), (7.8, 14.0)]);
    assert_eq!(steps_of(&h, 1).len(), 3, "the steps stay");
    h.key_press(Key::Backspace);
    h.run_steps(1);
    assert_eq!(segs(&h), [(0.0, 3.9), (7.8, 14.0)]);
    // `a` adds a segment in the gap at the playhead, at most 3 s long.
    h.state_mut().studio.session.clock.seek(4.0);
    h.key_press(Key::A);
    h.run_steps(1);
    let added = segs(&h)[1];
    assert!(
        (added.0 - 4.0).abs() < 1e-9 && (added.1 - 7.0).abs() < 1e-9,
        "{added:?}"
    );
    assert_eq!(studio(&h).selected, Some(1));
    // Drag the end edge of the new segment towards 7.5 s: it snaps to a frame (1/30 s).
    let lane = h.get_by_label("segment lane").rect();
    let duration = studio(&h).duration_secs();
    let x = |t: f64| lane.left() + (t / duration) as f32 * lane.width();
    let y = lane.center().y;
    h.drag_at(Pos2::new(x(7.0), y));
    h.run_steps(1);
    h.hover_at(Pos2::new(x(7.51), y));
    h.run_steps(1);
    h.drop_at(Pos2::new(x(7.51), y));
    h.run_steps(1);
    let end = segs(&h)[1].1;
    assert!((end - 7.5).abs() < 0.05, "{end}");
    assert!(
        ((end * 30.0).round() - end * 30.0).abs() < 1e-6,
        "on a frame: {end}"
    );
    // The edge cannot pass the next segment.
    h.drag_at(Pos2::new(x(end), y));
    h.run_steps(1);
    h.hover_at(Pos2::new(x(12.0), y));
    h.run_steps(1);
    h.drop_at(Pos2::new(x(12.0), y));
    h.run_steps(1);
    assert!(segs(&h)[1].1 <= 7.8 + 1e-9);
    // Each drag is one undo.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(1);
    assert!((segs(&h)[1].1 - end).abs() < 1e-9);
    settle(&mut h);
    snapshot(&mut h, "studio_timeline_edited");
}

#[test]
fn the_preview_plays_the_whole_lesson_with_step_lights_and_scrubs() {
    let (_dir, lesson) = sample_copy("cereal");
    let mut h = harness(Studio::new(options(&lesson, None)));
    h.get_by_label("lesson").click();
    settle(&mut h);
    let s = studio(&h);
    let plan = s.rehearsal.plan.as_ref().expect("the lesson is planned");
    assert_eq!(plan.steps.len(), 8);
    let report = s.rehearsal.sim.as_ref().expect("and simulated");
    let lights = s.rehearsal.lights();
    assert_eq!(lights.len(), 8);
    let _ = &report.goals;
    assert!(
        lights
            .iter()
            .all(|l| l.1 != sous::session::rehearsal::Light::Pending),
        "{lights:?}"
    );
    // Play: the preview's own clock moves (the second ▶ is the preview's).
    h.get_all_by_label("▶").nth(1).unwrap().click();
    h.run_steps(4);
    assert!(studio(&h).rehearsal.playing);
    let t = studio(&h).rehearsal.time_secs;
    assert!(t > 0.0);
    h.get_by_label("⏸").click();
    h.run_steps(1);
    assert!(!studio(&h).rehearsal.playing);
    // Dragging on the view orbits the camera.
    let yaw = h.state().studio.preview.camera.yaw_deg;
    h.drag_at(Pos2::new(780.0, 260.0));
    h.run_steps(1);
    h.hover_at(Pos2::new(840.0, 250.0));
    h.run_steps(1);
    h.drop_at(Pos2::new(840.0, 250.0));
    h.run_steps(1);
    assert_ne!(h.state().studio.preview.camera.yaw_deg, yaw);
    // Scrub to the pour and orbit the camera to the side.
    h.state_mut()
        .studio
        .session
        .apply(Command::PreviewSeek(19.0));
    h.get_by_label("camera").click();
    h.run_steps(2);
    h.get_by_label("side").click();
    h.run_steps(3);
    snapshot(&mut h, "studio_preview_lesson");
}

#[test]
fn generate_fills_a_segment_with_marked_steps_off_the_ui_thread_and_can_be_undone() {
    let (dir, lesson) = sample_copy("cereal");
    // A tiny model trained on the sample lessons (subtitles only: they have no video).
    let clips = dir.path().join("lessons.jsonl");
    let model = dir.path().join("model");
    cargo_bin_cmd!("sous")
        .args([
            "data",
            "lessons",
            &root().join("tests/data/lessons").display().to_string(),
        ])
        .args(["--jsonl", &clips.display().to_string()])
        .assert()
        .success();
    cargo_bin_cmd!("sous")
        .args([
            "train",
            "--data",
            &clips.display().to_string(),
            "--mode",
            "multitask",
        ])
        .args([
            "--config",
            "tiny",
            "--epochs",
            "40",
            "--batch-size",
            "4",
            "--lr",
            "1e-3",
        ])
        .args(["--seed", "1", "--out", &model.display().to_string()])
        .assert()
        .success();
    let mut h = harness(Studio::new(options(&lesson, Some(model))));
    h.state_mut().studio.session.apply(Command::Select(0));
    h.run_steps(1);
    h.get_by_label("✨ Generate this segment").click();
    h.run_steps(1);
    assert!(studio(&h).generation.is_some(), "running in the background");
    h.state_mut()
        .studio
        .session
        .poll_generation(Wait::UntilDone);
    h.run_steps(2);
    assert!(studio(&h).generation.is_none());
    let steps = steps_of(&h, 0);
    assert!(!steps.is_empty());
    assert!(
        steps.iter().all(|s| s.1 == Provenance::Generated),
        "{steps:?}"
    );
    let model_id = studio(&h).doc.lesson().segments[0].steps[0].model.clone();
    assert!(model_id.is_some());
    // Generate all keeps the segments a person wrote or edited (all three here but the
    // one just generated).
    h.get_by_label("Generate all").click();
    h.run_steps(1);
    h.state_mut()
        .studio
        .session
        .poll_generation(Wait::UntilDone);
    h.run_steps(1);
    assert_eq!(
        steps_of(&h, 2)[1],
        ("pour milk bowl".into(), Provenance::Edited)
    );
    h.get_by_label_contains("kept 2 segment(s)");
    // Undo brings back the person's steps of segment 1.
    while studio(&h).doc.undo_label() == Some("generate steps") {
        h.state_mut().studio.session.apply(Command::Undo);
    }
    assert_eq!(steps_of(&h, 0)[0], ("take bowl".into(), Provenance::Manual));
    // Cancel stops a running job.
    h.state_mut().studio.session.apply(Command::Generate {
        segment: None,
        streams: Default::default(),
    });
    h.state_mut()
        .studio
        .session
        .apply(Command::CancelGeneration);
    h.state_mut()
        .studio
        .session
        .poll_generation(Wait::UntilDone);
    assert!(studio(&h).generation.is_none());
}

#[test]
fn edits_survive_a_crash_through_the_autosave() {
    let (_dir, lesson) = sample_copy("cereal");
    {
        let mut h = harness(Studio::new(options(&lesson, None)));
        h.state_mut().studio.session.delete_step(0, 0);
        h.state_mut().studio.session.autosave_now();
        // The harness is dropped without saving: a crash.
    }
    assert_eq!(
        LoadedLesson::load(&lesson).unwrap().lesson.segments[0]
            .steps
            .len(),
        2
    );
    let mut h = harness(Studio::new(options(&lesson, None)));
    assert!(studio(&h).pending_restore.is_some());
    h.get_by_label_contains("unsaved edits from an earlier session");
    h.get_by_label("Unsaved edits from an earlier session were found.");
    snapshot(&mut h, "studio_restore");
    h.get_by_label("Restore them").click();
    h.run_steps(1);
    assert_eq!(studio(&h).doc.lesson().segments[0].steps.len(), 1);
    assert!(studio(&h).pending_restore.is_none());
    // Restoring is itself undoable.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(1);
    assert_eq!(studio(&h).doc.lesson().segments[0].steps.len(), 2);
}

/// A picker that answers each dialog with a path chosen by the test.
fn picker(answers: Rc<RefCell<Vec<(Pick, PathBuf)>>>) -> sous::ui::Picker {
    Box::new(move |pick, _dir| {
        let mut a = answers.borrow_mut();
        match a.iter().position(|(p, _)| *p == pick) {
            Some(i) => sous::ui::Picked::Chosen(a.remove(i).1),
            None => sous::ui::Picked::Cancelled,
        }
    })
}

#[test]
fn the_file_menu_exports_steps_and_the_plan_and_imports_epic_segments() {
    let (dir, lesson) = sample_copy("cereal");
    let csv = dir.path().join("steps.csv");
    let json = dir.path().join("steps.json");
    let plan = dir.path().join("trajectory.csv");
    let epic = dir.path().join("epic.csv");
    std::fs::write(
        &epic,
        "narration_id,participant_id,video_id,narration_timestamp,start_timestamp,stop_timestamp,start_frame,stop_frame,narration,verb,verb_class,noun,noun_class,all_nouns,all_noun_classes\n\
         P01_01_0,P01,P01_01,00:00:01.00,00:00:20.00,00:00:21.50,1200,1290,take cup,take,0,cup,13,['cup'],[13]\n",
    )
    .unwrap();
    let answers = Rc::new(RefCell::new(vec![
        (Pick::ExportStepsCsv, csv.clone()),
        (Pick::ExportStepsJson, json.clone()),
        (Pick::ExportPlanCsv, plan.clone()),
        (Pick::ExportPlanRobot, dir.path().join("robot")),
        (Pick::ExportSegmentRobot, dir.path().join("segment")),
        (Pick::ImportEpic, epic.clone()),
    ]));
    let mut studio_ = Studio::new(options(&lesson, None));
    studio_.picker = picker(answers.clone());
    let mut h = harness(studio_);
    // The preview plans the first segment; the segment's export waits for it.
    h.state_mut().studio.wait_background();
    h.run_steps(2);
    for item in [
        "Steps as CSV (EPIC columns)…",
        "Steps as JSON…",
        "Plan of the lesson: joint trajectory CSV…",
        "Plan of the lesson for the robot (ROS 2, MCAP)…",
        "Plan of segment 1 only, for the robot…",
    ] {
        h.get_by_label("File").click();
        h.run_steps(2);
        h.get_by_label("Export").hover();
        h.run_steps(2);
        h.get_by_label(item).click();
        h.run_steps(2);
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with(
        "narration_id,participant_id,video_id,narration_timestamp,start_timestamp,stop_timestamp,start_frame,stop_frame,narration,verb,verb_class"
    ));
    assert_eq!(text.lines().count(), 1 + 8);
    // The export reads back into the same segments and steps.
    let rows = sous::data::read_epic_rows(
        &csv,
        &sous::steps::Vocabulary::epic100(),
        sous::data::UnknownClasses::Refuse,
    )
    .unwrap();
    let all: Vec<_> = rows.iter().collect();
    let back = sous::data::segments_from_rows(&all);
    let here: Vec<_> = studio(&h)
        .doc
        .lesson()
        .segments
        .iter()
        .filter(|s| !s.steps.is_empty())
        .cloned()
        .collect();
    assert_eq!(back.len(), here.len());
    for (b, s) in back.iter().zip(&here) {
        assert_eq!(b.steps, s.steps);
        assert!((b.start_secs - s.start_secs).abs() <= 0.005);
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["segments"].as_array().unwrap().len(), 3);
    let traj = std::fs::read_to_string(&plan).unwrap();
    assert!(traj.starts_with("t,joint1"), "{traj}");
    // For the robot: the same CSV beside the ROS 2 files.
    let robot = dir.path().join("robot");
    assert_eq!(
        std::fs::read_to_string(robot.join("trajectory.csv")).unwrap(),
        traj
    );
    let ros: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(robot.join("joint_trajectory.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(ros["type"], "trajectory_msgs/msg/JointTrajectory");
    assert_eq!(ros["message"]["joint_names"][0], "joint1");
    assert!(
        robot.join("trajectory.mcap").is_file() && robot.join("joint_trajectory.yaml").is_file()
    );
    // The lesson's export is the whole lesson (all its steps planned: here its second step
    // fails and the arm, holding the bowl, does nothing after it, so the two are as long),
    // the segment's only its own; each message says which.
    let points = |dir: &Path| {
        let v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("joint_trajectory.json")).unwrap(),
        )
        .unwrap();
        v["message"]["points"].as_array().unwrap().len()
    };
    let segment = dir.path().join("segment");
    assert!(points(&robot) >= points(&segment));
    let texts = studio(&h).notices.texts();
    assert!(
        texts
            .iter()
            .any(|t| t.contains("the plan of the whole lesson")),
        "{texts:?}"
    );
    assert!(
        texts
            .iter()
            .any(|t| t.contains("the plan of segment 1 of 3")),
        "{texts:?}"
    );
    h.get_by_label("File").click();
    h.run_steps(2);
    h.get_by_label("Import segments").hover();
    h.run_steps(2);
    h.get_by_label("EPIC-KITCHENS CSV…").click();
    h.run_steps(2);
    let segs = &studio(&h).doc.lesson().segments;
    assert_eq!(segs.len(), 4);
    assert_eq!(segs[3].start_secs, 20.0);
    assert_eq!(segs[3].steps[0].step, "take cup");
    assert!(answers.borrow().is_empty(), "every dialog was asked for");

    // A real EPIC-KITCHENS-100 file (one video's rows, unchanged): every row a segment, its
    // classes from the official lists, the narration as the segment's subtitle.
    let official =
        std::fs::read_to_string(root().join("tests/data/epic100/EPIC_100_validation.csv")).unwrap();
    let mut lines = official.lines();
    let mut real = format!("{}\n", lines.next().unwrap());
    for line in lines.filter(|l| l.split(',').nth(2) == Some("P01_12")) {
        real.push_str(line);
        real.push('\n');
    }
    let real_path = dir.path().join("P01_12.csv");
    std::fs::write(&real_path, real).unwrap();
    answers.borrow_mut().push((Pick::ImportEpic, real_path));
    h.get_by_label("File").click();
    h.run_steps(2);
    h.get_by_label("Import segments").hover();
    h.run_steps(2);
    h.get_by_label("EPIC-KITCHENS CSV…").click();
    h.run_steps(2);
    let s = studio(&h);
    assert_eq!(s.doc.lesson().segments.len(), 4 + 20, "{:?}", s.notices);
    let vocab = sous::steps::Vocabulary::epic100();
    for seg in &s.doc.lesson().segments {
        for step in &seg.steps {
            sous::steps::Step::parse(&step.step, &vocab).unwrap();
        }
    }
}

#[test]
fn bad_input_opens_the_studio_with_a_message_for_each_problem() {
    let dir = tempfile::tempdir().unwrap();
    let lesson = dir.path().join("broken");
    std::fs::create_dir_all(&lesson).unwrap();
    std::fs::write(lesson.join("video.mp4"), b"not a video at all").unwrap();
    std::fs::write(
        lesson.join("lesson.json"),
        r#"{"format": "sous.lesson/1", "video": "video.mp4", "subtitles": "missing.srt",
            "scene": "no-scene.json",
            "segments": [{"start_secs": 0, "end_secs": 2, "steps": [{"step": "frobnicate bowl"}]}]}"#,
    )
    .unwrap();
    let h = harness(Studio::new(options(
        &lesson,
        Some(dir.path().join("no-model")),
    )));
    let texts = studio(&h).notices.texts();
    let has = |needle: &str| texts.iter().any(|t| t.contains(needle));
    assert!(has("cannot play the video"), "{texts:?}");
    assert!(has("video.mp4"), "{texts:?}");
    assert!(has("missing.srt"), "{texts:?}");
    assert!(has("no-scene.json"), "{texts:?}");
    assert!(has("no-model"), "{texts:?}");
    // The unknown step is shown as text to fix, not dropped.
    h.get_by_label("Segment 1 of 1");
    let dismiss = h.get_all_by_label("✖").count();
    assert!(dismiss >= 4);
    // A lesson that does not parse: an empty studio and the parse error.
    std::fs::write(lesson.join("lesson.json"), "{ not json").unwrap();
    let h2 = harness(Studio::new(options(&lesson, None)));
    let texts = h2.state().studio.session.notices.texts();
    assert!(
        texts
            .iter()
            .any(|t| t.contains("cannot open the lesson") && t.contains("lesson.json")),
        "{texts:?}"
    );
    drop(h2);
    // Paths change per run: the snapshot is of a lesson whose messages name fixed files.
    let fixed = PathBuf::from("tests/data/broken-lesson");
    let mut h3 = harness(Studio::new(options(&fixed, None)));
    h3.run_steps(2);
    snapshot(&mut h3, "studio_bad_input");
}

#[test]
fn a_video_plays_on_the_frame_clock_with_its_subtitle_over_it() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("clip.mp4");
    common::media::ffmpeg(&[
        "-f",
        "lavfi",
        "-i",
        "testsrc2=size=320x180:rate=25:duration=4",
        "-f",
        "lavfi",
        "-i",
        "sine=frequency=440:duration=4",
        "-c:v",
        "libx264",
        "-pix_fmt",
        "yuv420p",
        "-c:a",
        "aac",
        "-shortest",
        video.to_str().unwrap(),
    ]);
    std::fs::write(
        dir.path().join("clip.srt"),
        "1\n00:00:00,500 --> 00:00:03,000\nPour the milk.\n",
    )
    .unwrap();
    // Opening a video as if it were a lesson is refused with a message.
    let s = Session::new(options(&video, None));
    assert!(
        s.notices
            .items()
            .iter()
            .any(|n| n.text.contains("cannot open the lesson"))
    );
    drop(s);
    // File > New lesson from a video asks for the video, then where the lesson goes, and
    // makes the folder every command expects there: lesson.json, the video, its subtitles,
    // the bundled kitchen as its scene. The window's title follows.
    let (_d, cereal) = sample_copy("cereal");
    let mut s = Studio::new(options(&cereal, None));
    let lessons = dir.path().join("my lessons");
    std::fs::create_dir_all(&lessons).unwrap();
    s.picker = picker(Rc::new(RefCell::new(vec![
        (Pick::NewFromVideo, video.clone()),
        (Pick::NewLessonFolder, lessons.clone()),
    ])));
    assert!(
        s.window_title().starts_with("cereal ("),
        "{}",
        s.window_title()
    );
    let mut h = harness(s);
    h.get_by_label("File").click();
    h.run_steps(2);
    h.get_by_label("New lesson from a video…").click();
    settle(&mut h);
    let st = studio(&h);
    assert_eq!(st.doc.path(), lessons.join("clip/lesson.json"));
    for f in ["clip.mp4", "clip.srt"] {
        assert!(lessons.join("clip").join(f).is_file(), "{f}");
    }
    assert_eq!(st.doc.lesson().scene.as_deref(), Some("sous:kitchen"));
    assert!(st.workbench.is_some(), "the lesson previews in its kitchen");
    assert!(
        h.state().studio.window_title().starts_with("clip ("),
        "{}",
        h.state().studio.window_title()
    );
    let v = st.video.as_ref().expect("the video opened");
    assert_eq!((v.probe.width, v.probe.height), (320, 180));
    assert!((st.duration_secs() - 4.0).abs() < 0.1);
    assert!(!st.waveform.is_empty(), "the waveform of the audio track");
    // Frame steps are the video's (25 fps); the subtitle shows at 1 s.
    h.state_mut().studio.session.clock.seek(1.0);
    h.key_press(Key::ArrowRight);
    h.run_steps(1);
    assert!((studio(&h).clock.position_secs() - 1.04).abs() < 1e-9);
    let cue = studio(&h).doc.cues().and_then(|t| t.text_at(1.04));
    assert_eq!(cue.as_deref(), Some("Pour the milk."));
    h.key_press(Key::A);
    h.run_steps(1);
    assert_eq!(studio(&h).doc.lesson().segments.len(), 1);
    h.key_press(Key::Space);
    h.run_steps(5);
    assert!(studio(&h).clock.position_secs() > 1.04);
    // The pause is handled before the seek, so the playhead stays at 1 s however slow the
    // frames are; settle waits for the video's frame there.
    h.key_press(Key::Space);
    h.run_steps(1);
    assert!(!studio(&h).clock.playing);
    h.state_mut().studio.session.clock.seek(1.0);
    settle(&mut h);
    assert!((studio(&h).clock.position_secs() - 1.0).abs() < 1e-9);
    snapshot(&mut h, "studio_video");
    // Toggling the subtitle overlay.
    h.state_mut().studio.view.show_subtitles = false;
    h.run_steps(1);
    assert!(!h.state().studio.view.show_subtitles);
}

#[test]
fn sous_screenshot_draws_the_studio_without_a_window() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("shot.png");
    let (_d, lesson) = sample_copy("cereal");
    let report: serde_json::Value = serde_json::from_slice(
        &cargo_bin_cmd!("sous")
            .env_remove("DISPLAY")
            .args([
                "screenshot",
                lesson.to_str().unwrap(),
                "--at",
                "9",
                "--size",
                "1200x800",
            ])
            .args(["--out", out.to_str().unwrap(), "--json"])
            .assert()
            .success()
            .get_output()
            .stdout,
    )
    .unwrap();
    assert_eq!(report["segment"], 3);
    let img = image::open(&out).unwrap();
    assert_eq!((img.width(), img.height()), (1200, 800));
    cargo_bin_cmd!("sous")
        .args([
            "screenshot",
            lesson.to_str().unwrap(),
            "--segment",
            "9",
            "--out",
            out.to_str().unwrap(),
        ])
        .assert()
        .code(1)
        .stderr(predicates::str::contains("the lesson has 3 segments"));
    // A lesson that cannot be opened: the picture shows the studio's message, and the exit
    // code says so too, for scripts.
    let broken = dir.path().join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("lesson.json"), "{ not a lesson").unwrap();
    let broken_shot = dir.path().join("broken.png");
    cargo_bin_cmd!("sous")
        .env_remove("DISPLAY")
        .args(["screenshot", broken.to_str().unwrap(), "--out"])
        .arg(&broken_shot)
        .assert()
        .code(1)
        .stderr(predicates::str::contains("lesson.json"))
        .stderr(predicates::str::contains("the lesson could not be opened"));
    assert!(broken_shot.is_file());
    // `sous` alone opens the studio on the sample lesson: without a display that is a clear
    // error, not a panic.
    cargo_bin_cmd!("sous")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .assert()
        .code(1)
        .stderr(predicates::str::contains("no display"));
    cargo_bin_cmd!("sous")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .args(["studio", lesson.to_str().unwrap()])
        .assert()
        .code(1)
        .stderr(predicates::str::contains("no display"));
}

#[test]
fn the_real_window_runs_under_xvfb() {
    // scripts/setup installs Xvfb; CI runs this test on its virtual display.
    let (_d, lesson) = sample_copy("cereal");
    let out = std::process::Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1600x1000x24"])
        .arg(assert_cmd::cargo::cargo_bin!("sous"))
        .args([
            "studio",
            lesson.to_str().unwrap(),
            "--mute",
            "--bench-frames",
            "20",
            "--json",
        ])
        .output()
        .expect("xvfb-run (scripts/setup installs xvfb)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stats: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(stats["frames"].as_u64().unwrap() >= 20, "{stats}");
    assert!(stats["p50_ms"].as_f64().unwrap() > 0.0);
}

#[test]
fn the_quick_start_ends_in_the_studio_window_on_the_cereal_lesson() {
    // scripts/quickstart ends with `scripts/open-studio target/release/sous`: the same command
    // with this build's binary, on a virtual display, the window's own pixels captured.
    let home = tempfile::tempdir().unwrap();
    let window = home.path().join("window.png");
    let out = std::process::Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1600x1000x24"])
        .arg(root().join("scripts/open-studio"))
        .arg(assert_cmd::cargo::cargo_bin!("sous"))
        .args(["--mute", "--json", "--capture"])
        .arg(&window)
        .env("HOME", home.path())
        .env("XDG_CONFIG_HOME", home.path().join("config"))
        .env("XDG_DATA_HOME", home.path().join("data"))
        .env("SOUS_TEXT_ENCODER", common::text_encoder())
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .expect("xvfb-run (scripts/setup installs xvfb)");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    // Quiet: nothing on stderr calls itself an error.
    assert!(!err.to_lowercase().contains("error"), "{err}");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (report["width"].as_u64(), report["height"].as_u64()),
        (Some(1440), Some(900))
    );
    let messages = report["messages"].to_string();
    assert!(
        !messages.contains("failed") && !messages.contains("no model"),
        "{messages}"
    );
    // The window shows what `sous screenshot` draws offscreen of the same lesson.
    let offscreen = home.path().join("offscreen.png");
    cargo_bin_cmd!("sous")
        .args(["screenshot", "assets/lessons/cereal", "--out"])
        .arg(&offscreen)
        .current_dir(root())
        .env("HOME", home.path())
        .env("XDG_CONFIG_HOME", home.path().join("config"))
        .assert()
        .success();
    let a = image::open(&window).unwrap().to_rgb8();
    let b = image::open(&offscreen).unwrap().to_rgb8();
    assert_eq!(a.dimensions(), b.dimensions());
    let same = a
        .pixels()
        .zip(b.pixels())
        .filter(|(p, q)| (0..3).all(|c| (p[c] as i32 - q[c] as i32).abs() <= 24))
        .count();
    let share = same as f64 / (a.width() * a.height()) as f64;
    assert!(
        share > 0.9,
        "only {:.1} % of the pixels agree",
        share * 100.0
    );
    // Opening a lesson changes nothing in it.
    assert!(
        !root()
            .join("assets/lessons/cereal/lesson.json.autosave")
            .exists()
    );
}

#[test]
fn the_file_menu_opens_saves_as_remembers_recent_lessons_and_imports_youcook_segments() {
    let (dir, cereal) = sample_copy("cereal");
    let (_d2, coffee) = sample_copy("coffee");
    let saved_as = dir.path().join("elsewhere/cereal-copy.json");
    std::fs::create_dir_all(saved_as.parent().unwrap()).unwrap();
    let youcook = dir.path().join("youcook.json");
    std::fs::write(
        &youcook,
        r#"{"database": {"abc123": {"subset": "validation", "annotations": [
            {"id": 0, "segment": [15, 18], "sentence": "pour some milk over the cereal"}]}}}"#,
    )
    .unwrap();
    let answers = Rc::new(RefCell::new(vec![
        (Pick::SaveLessonAs, saved_as.clone()),
        (Pick::OpenLesson, coffee.clone()),
        (Pick::ImportYouCook, youcook.clone()),
    ]));
    let mut opts = options(&cereal, None);
    opts.recent_file = Some(dir.path().join("config/recent.json"));
    let settings = dir.path().join("config/settings.json");
    opts.settings_file = Some(settings.clone());
    let mut s = Studio::new(opts);
    s.picker = picker(answers.clone());
    let mut h = harness(s);
    let menu = |h: &mut Harness<'static, StudioApp>, item: &str| {
        h.get_by_label("File").click();
        h.run_steps(2);
        h.get_by_label(item).click();
        h.run_steps(2);
    };
    // Save as: the subtitles path is rewritten to still name the same file, which now lies
    // outside the copy's folder: kept as the user's choice, in their settings.
    menu(&mut h, "Save as…");
    assert!(matches!(
        LoadedLesson::load_with_settings(&saved_as, None),
        Err(sous::lesson::LessonError::Outside { .. })
    ));
    let copy = LoadedLesson::load_with_settings(&saved_as, Some(&settings)).unwrap();
    assert_eq!(
        copy.lesson.subtitles.as_deref(),
        Some("../cereal/subtitles.srt")
    );
    assert!(copy.subtitle_track().unwrap().is_some());
    assert_eq!(studio(&h).doc.path(), saved_as.as_path());
    // Open another lesson.
    menu(&mut h, "Open lesson…");
    assert_eq!(
        studio(&h).doc.lesson().metadata.title.as_deref(),
        Some("Instant coffee")
    );
    // YouCookII segments come in as captions of an unnamed video when the file holds one.
    let before = studio(&h).doc.lesson().segments.len();
    h.get_by_label("File").click();
    h.run_steps(2);
    h.get_by_label("Import segments").hover();
    h.run_steps(2);
    h.get_by_label("YouCookII JSON…").click();
    h.run_steps(2);
    let segs = &studio(&h).doc.lesson().segments;
    assert_eq!(segs.len(), before + 1);
    let imported = segs.iter().find(|s| s.start_secs == 15.0).unwrap();
    assert_eq!(
        imported.caption.as_deref(),
        Some("pour some milk over the cereal")
    );
    // Both lessons are in the recent list, newest first; choosing one opens it.
    h.get_by_label("File").click();
    h.run_steps(2);
    h.get_by_label("Recent lessons").hover();
    h.run_steps(2);
    let recent = studio(&h).recent.paths().to_vec();
    assert_eq!(recent.len(), 3, "{recent:?}");
    assert!(recent[0].ends_with("coffee/lesson.json"), "{recent:?}");
    h.get_by_label(&recent[1].display().to_string()).click();
    h.run_steps(2);
    assert_eq!(studio(&h).doc.path(), saved_as.as_path());
    assert!(answers.borrow().is_empty());
}

#[test]
fn without_a_gpu_adapter_the_studio_opens_with_opengl_and_screenshots_say_what_to_install() {
    // No Vulkan driver at all (the loader finds none) and no GL fallback.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("shot.png");
    let no_adapter = |cmd: &mut std::process::Command| {
        cmd.env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
            .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
            .env("WGPU_BACKEND", "vulkan");
    };
    let mut shot = std::process::Command::new(assert_cmd::cargo::cargo_bin!("sous"));
    shot.args(["screenshot", "--out", out.to_str().unwrap()]);
    no_adapter(&mut shot);
    let o = shot.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("mesa-vulkan-drivers") && !err.contains("panicked"),
        "{err}"
    );
    assert!(!out.exists());
    let mut window = std::process::Command::new("xvfb-run");
    window
        .args(["-a", "-s", "-screen 0 1600x1000x24"])
        .arg(assert_cmd::cargo::cargo_bin!("sous"))
        .args(["studio", "--mute", "--bench-frames", "5"]);
    no_adapter(&mut window);
    window.args(["--json"]);
    let o = window
        .output()
        .expect("xvfb-run (scripts/setup installs xvfb)");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // The window opens anyway, drawn with OpenGL, and says why there is no arm preview.
    let stats: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stats["adapter"], "OpenGL (glow)", "{stats}");
    let messages = stats["messages"].as_array().unwrap();
    assert!(
        messages
            .iter()
            .any(|m| m.as_str().unwrap().contains("no arm preview")),
        "{stats}"
    );
}

/// The bundled sample lessons, copied with the scene and robot their paths name.
fn bundled_sample(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    for sub in ["scenes", "robots"] {
        let to = dir.path().join(sub);
        std::fs::create_dir_all(&to).unwrap();
        for entry in std::fs::read_dir(root().join("assets").join(sub)).unwrap() {
            let entry = entry.unwrap();
            std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
        }
    }
    let lesson = dir.path().join("lessons").join(name);
    std::fs::create_dir_all(&lesson).unwrap();
    for entry in std::fs::read_dir(root().join("assets/lessons").join(name)).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), lesson.join(entry.file_name())).unwrap();
    }
    (dir, lesson)
}

#[test]
fn the_bundled_model_generates_in_the_studio_on_the_bundled_sample_lessons() {
    for name in ["cereal", "coffee", "drinks"] {
        let (_dir, lesson) = bundled_sample(name);
        let model = root().join("models/default");
        let mut h = harness(Studio::new(options(&lesson, Some(model))));
        let s = studio(&h);
        assert!(
            s.notices
                .items()
                .iter()
                .all(|n| n.level != sous::session::notices::Level::Error),
            "{name}: {:?}",
            s.notices.items()
        );
        assert!(s.video.is_some(), "{name}: the video opens");
        assert!(
            s.workbench.is_some(),
            "{name}: the kitchen is its workbench"
        );
        let segments = s.doc.lesson().segments.len();
        assert!(segments >= 2, "{name}");
        h.get_by_label("Generate all").click();
        h.run_steps(1);
        h.state_mut()
            .studio
            .session
            .poll_generation(Wait::UntilDone);
        h.run_steps(2);
        let s = studio(&h);
        assert!(s.generation.is_none());
        assert!(
            s.notices
                .items()
                .iter()
                .all(|n| n.level != sous::session::notices::Level::Error),
            "{name}: {:?}",
            s.notices.items()
        );
        for i in 0..segments {
            let steps = steps_of(&h, i);
            assert!(!steps.is_empty(), "{name} {i}");
            assert!(
                steps.iter().all(|s| s.1 == Provenance::Generated),
                "{name} {i}"
            );
        }
    }
}

// ---- teacher mode ------------------------------------------------------------------------

fn teacher_harness(
    lesson: &Path,
    model: Option<PathBuf>,
    mic: FakeMicrophone,
) -> Harness<'static, StudioApp> {
    let mut s = Studio::new(options(lesson, model));
    s.session.teacher.microphone = Box::new(mic);
    let mut h = harness(s);
    h.get_by_label("Teacher").click();
    h.run_steps(2);
    assert!(h.state().studio.view.teacher_mode);
    h
}

/// Runs frames until the recorder has `samples` (the fake microphone sends them at once).
fn record_until(h: &mut Harness<'static, StudioApp>, samples: u64) {
    let start = std::time::Instant::now();
    while studio(h)
        .teacher
        .recorder
        .as_ref()
        .is_some_and(|r| r.samples() < samples && r.failure().is_none())
    {
        assert!(
            start.elapsed().as_secs() < 20,
            "the recording did not arrive"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    h.run_steps(2);
}

#[test]
fn a_teacher_records_a_narration_from_a_fake_microphone_stops_and_retakes() {
    let (_dir, lesson) = sample_copy("cereal");
    let mut h = teacher_harness(&lesson, None, FakeMicrophone::tone(1.0, 16_000));
    h.get_by_label("⏺ Record").click();
    h.run_steps(1);
    assert!(studio(&h).teacher.recorder.is_some());
    record_until(&mut h, 16_000);
    h.get_by_label_contains("⏺ 0:01.00");
    snapshot(&mut h, "teacher_recording");
    h.get_by_label("⏹ Stop").click();
    h.run_steps(1);
    let wav = lesson.join("narration.wav");
    assert_eq!(
        studio(&h).doc.lesson().audio.as_deref(),
        Some("narration.wav")
    );
    assert_eq!(hound::WavReader::open(&wav).unwrap().len(), 16_000);
    assert_eq!(studio(&h).doc.undo_label(), Some("record narration"));
    settle(&mut h);
    assert!(!studio(&h).waveform.is_empty(), "the narration is drawn");
    h.get_by_label("Narration: narration.wav");
    h.get_by_label_contains("Needs Whisper weights, which sous does not ship");
    // Retake records a new take that replaces the narration; the first take's file stays
    // (the undo history names it).
    h.get_by_label("↺ Retake").click();
    h.run_steps(1);
    assert_eq!(studio(&h).doc.lesson().audio, None);
    assert!(studio(&h).teacher.recorder.is_some());
    // Retake during a take throws that take away.
    h.get_by_label("↺ Retake").click();
    h.run_steps(1);
    record_until(&mut h, 16_000);
    h.get_by_label("⏹ Stop").click();
    h.run_steps(1);
    assert_eq!(
        studio(&h).doc.lesson().audio.as_deref(),
        Some("narration-2.wav")
    );
    assert!(lesson.join("narration.wav").exists());
    assert!(!lesson.join("narration-3.wav").exists());
    // Undo puts the first take back.
    h.state_mut().studio.session.apply(Command::Undo);
    h.state_mut().studio.session.apply(Command::Undo);
    assert_eq!(
        studio(&h).doc.lesson().audio.as_deref(),
        Some("narration.wav")
    );
    h.state_mut().studio.session.apply(Command::Redo);
    h.state_mut().studio.session.apply(Command::Redo);
    // Saved, the lesson names its narration.
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run_steps(1);
    let saved = LoadedLesson::load(&lesson).unwrap();
    assert_eq!(saved.lesson.audio.as_deref(), Some("narration-2.wav"));
}

#[test]
fn without_a_microphone_or_when_it_is_unplugged_the_teacher_gets_a_message_and_keeps_the_take() {
    let (_dir, lesson) = sample_copy("cereal");
    let mut none = FakeMicrophone::tone(1.0, 16_000);
    none.absent = true;
    let mut h = teacher_harness(&lesson, None, none);
    h.get_by_label("⏺ Record").click();
    h.run_steps(2);
    assert!(studio(&h).teacher.recorder.is_none());
    h.get_all_by_label_contains("no microphone").next().unwrap();
    assert!(!lesson.join("narration.wav").exists());
    assert!(!studio(&h).doc.is_dirty(), "the lesson is untouched");

    let (_dir, lesson) = sample_copy("cereal");
    let mut lost = FakeMicrophone::tone(0.5, 16_000);
    lost.lose_after = true;
    let mut h = teacher_harness(&lesson, None, lost);
    h.get_by_label("⏺ Record").click();
    h.run_steps(1);
    let start = std::time::Instant::now();
    while studio(&h).teacher.recorder.is_some() {
        assert!(start.elapsed().as_secs() < 20);
        std::thread::sleep(std::time::Duration::from_millis(5));
        h.run_steps(1);
    }
    // The take stopped itself; the 0.5 s recorded are the narration.
    h.get_all_by_label_contains("are kept in the file")
        .next()
        .unwrap();
    assert_eq!(
        studio(&h).doc.lesson().audio.as_deref(),
        Some("narration.wav")
    );
    assert_eq!(
        hound::WavReader::open(lesson.join("narration.wav"))
            .unwrap()
            .len(),
        8_000
    );
}

#[test]
fn subtitle_cues_are_added_split_edited_dragged_undone_and_saved() {
    let (_dir, lesson) = sample_copy("cereal");
    let mut h = teacher_harness(&lesson, None, FakeMicrophone::tone(0.1, 16_000));
    let cues = |h: &Harness<'static, StudioApp>| -> Vec<(f64, f64, String)> {
        studio(h)
            .doc
            .cues()
            .unwrap()
            .cues()
            .iter()
            .map(|c| (c.start_secs, c.end_secs, c.text.clone()))
            .collect()
    };
    assert_eq!(cues(&h).len(), 4);
    // A cue in the gap at 7.6 s (up to 2 s, before the next cue at 8 s).
    h.state_mut().studio.session.clock.seek(7.6);
    h.get_by_label("➕ Cue").click();
    h.run_steps(1);
    assert_eq!(cues(&h).len(), 5);
    assert_eq!(studio(&h).teacher.selected_cue, Some(2));
    assert_eq!((cues(&h)[2].0, cues(&h)[2].1), (7.6, 8.0));
    h.get_by_label("cue text").click();
    h.run_steps(1);
    h.get_by_label("cue text").type_text("Enjoy your breakfast");
    h.run_steps(1);
    assert_eq!(cues(&h)[2].2, "Enjoy your breakfast");
    // The keystrokes are one undo step.
    h.state_mut().studio.session.apply(Command::Undo);
    h.run_steps(1);
    assert_eq!(cues(&h)[2].2, "");
    h.state_mut().studio.session.apply(Command::Redo);
    h.run_steps(1);
    assert_eq!(cues(&h)[2].2, "Enjoy your breakfast");
    // Select the milk cue on the lane and split it at 10 s: the words are shared out.
    let lane = h.get_by_label("cue lane").rect();
    let duration = studio(&h).duration_secs();
    let x = |t: f64| lane.left() + (t / duration) as f32 * lane.width();
    let y = lane.center().y;
    // A click: press and release on the cue.
    h.drag_at(Pos2::new(x(9.0), y));
    h.run_steps(1);
    h.drop_at(Pos2::new(x(9.0), y));
    h.run_steps(1);
    assert_eq!(studio(&h).teacher.selected_cue, Some(3));
    h.state_mut().studio.session.clock.seek(10.0);
    h.get_by_label("✂ Split cue").click();
    h.run_steps(1);
    let c = cues(&h);
    assert_eq!(c.len(), 6);
    assert_eq!((c[3].0, c[3].1), (8.0, 10.0));
    assert_eq!((c[4].0, c[4].1), (10.0, 11.5));
    assert_eq!(
        format!("{} {}", c[3].2, c[4].2),
        "Then take the milk and pour it over the cereal."
    );
    // Drag the first cue's end edge from 3.8 s to about 3.5 s: it snaps to a frame.
    h.drag_at(Pos2::new(x(3.8), y));
    h.run_steps(1);
    h.hover_at(Pos2::new(x(3.51), y));
    h.run_steps(1);
    h.drop_at(Pos2::new(x(3.51), y));
    h.run_steps(1);
    let end = cues(&h)[0].1;
    assert!((end - 3.5).abs() < 0.05, "{end}");
    assert_eq!(studio(&h).doc.undo_label(), Some("move cue edge"));
    settle(&mut h);
    snapshot(&mut h, "teacher_cues");
    // Saving writes the subtitle file; the segments' subtitle text follows the cues.
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run_steps(1);
    let saved = LoadedLesson::load(&lesson).unwrap();
    let track = saved.subtitle_track().unwrap().unwrap();
    assert_eq!(track.cues().len(), 6);
    assert_eq!(track.cues()[2].text, "Enjoy your breakfast");
    assert!((track.cues()[0].end_secs - end).abs() < 1e-3);
    // Delete the selected cue; undo brings it back.
    h.state_mut().studio.session.teacher.selected_cue = Some(2);
    h.get_by_label("🗑 Delete cue").click();
    h.run_steps(1);
    assert_eq!(cues(&h).len(), 5);
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(1);
    assert_eq!(cues(&h).len(), 6);
}

#[test]
fn a_lesson_without_subtitles_gets_a_subtitle_file_with_its_first_cue_and_segments_from_cues() {
    let dir = tempfile::tempdir().unwrap();
    let lesson = dir.path().join("talk");
    std::fs::create_dir_all(&lesson).unwrap();
    std::fs::write(
        lesson.join("lesson.json"),
        r#"{"format": "sous.lesson/1", "scene": "kitchen.json"}"#,
    )
    .unwrap();
    std::fs::copy(
        root().join("assets/scenes/kitchen.json"),
        lesson.join("kitchen.json"),
    )
    .unwrap();
    let mut h = teacher_harness(&lesson, None, FakeMicrophone::tone(0.1, 16_000));
    assert!(studio(&h).doc.cues().is_none());
    h.get_by_label("➕ Cue").click();
    h.run_steps(1);
    assert_eq!(
        studio(&h).doc.cues().map(|c| c.cues().len()),
        Some(1),
        "{:?}",
        studio(&h).notices.items()
    );
    assert_eq!(studio(&h).teacher.selected_cue, Some(0));
    h.get_by_label("cue text").click();
    h.get_by_label("cue text").type_text("take the bowl");
    h.run_steps(1);
    assert_eq!(
        studio(&h).doc.lesson().subtitles.as_deref(),
        Some("subtitles.srt")
    );
    h.get_by_label("Segments from cues").click();
    h.run_steps(1);
    let segs = &studio(&h).doc.lesson().segments;
    assert_eq!(segs.len(), 1);
    assert_eq!((segs[0].start_secs, segs[0].end_secs), (0.0, 1.0));
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run_steps(1);
    let srt = std::fs::read_to_string(lesson.join("subtitles.srt")).unwrap();
    assert!(srt.contains("take the bowl"), "{srt}");
    // A subtitle file that cannot be read is not overwritten by cue edits.
    std::fs::write(lesson.join("subtitles.srt"), "1\nnot a timing line\n").unwrap();
    let mut h = teacher_harness(&lesson, None, FakeMicrophone::tone(0.1, 16_000));
    h.get_by_label("➕ Cue").click();
    h.run_steps(1);
    h.get_all_by_label_contains("cannot be edited")
        .next()
        .unwrap();
    assert_eq!(
        std::fs::read_to_string(lesson.join("subtitles.srt")).unwrap(),
        "1\nnot a timing line\n"
    );
}

#[test]
fn speech_alone_generates_steps_without_the_video() {
    let (_dir, lesson) = bundled_sample("cereal");
    let model = root().join("models/default");
    let mut h = teacher_harness(
        &lesson,
        Some(model.clone()),
        FakeMicrophone::tone(0.1, 16_000),
    );
    let segments = studio(&h).doc.lesson().segments.len();
    h.get_by_label("✨ Generate from speech").click();
    h.run_steps(1);
    assert!(studio(&h).generation.is_some());
    h.state_mut()
        .studio
        .session
        .poll_generation(Wait::UntilDone);
    h.run_steps(2);
    assert!(
        studio(&h)
            .notices
            .items()
            .iter()
            .all(|n| n.level != sous::session::notices::Level::Error),
        "{:?}",
        studio(&h).notices.items()
    );
    for i in 0..segments {
        let steps = steps_of(&h, i);
        assert!(!steps.is_empty(), "segment {i}");
        assert!(steps.iter().all(|s| s.1 == Provenance::Generated));
    }
    // The speech path reads no pictures: the same features as the narration alone.
    let loaded = LoadedLesson::load(&lesson).unwrap();
    let vocab = sous::steps::Vocabulary::epic100();
    let m = sous::model::checkpoint::load_for(&model, &candle_core::Device::Cpu, &vocab).unwrap();
    let subs = loaded.segment_subtitles().unwrap();
    let f = sous::model::lesson_gen::extract_stream_features(
        &loaded,
        &m,
        &subs,
        sous::model::lesson_gen::Streams::Speech,
    )
    .unwrap();
    assert_eq!(f.len(), segments);
    assert!(f.iter().all(|s| s.visual.is_none()));
    let all = sous::model::lesson_gen::extract_lesson_features(&loaded, &m, &subs).unwrap();
    assert!(all.iter().all(|s| s.visual.is_some()));
}

#[test]
fn corrections_fine_tune_the_model_in_the_background_and_a_better_model_is_switched_to_on_accept() {
    let (dir, lesson) = sample_copy("cereal");
    let models = dir.path().join("models");
    let base = root().join("models/default");
    let mut opts = options(&lesson, Some(base.clone()));
    opts.models_dir = Some(models.clone());
    let mut h = harness(Studio::new(opts));
    h.get_by_label_contains("model: sous-default: METEOR");
    // A full run from the menu.
    h.get_by_label("Model").click();
    h.run_steps(2);
    h.get_by_label("Fine-tune on my corrections…").click();
    h.run_steps(2);
    h.get_by_label("Start").click();
    h.run_steps(1);
    assert!(
        studio(&h).finetune.job.is_some(),
        "training in the background"
    );
    h.state_mut().studio.session.poll_fine_tune(Wait::UntilDone);
    h.run_steps(2);
    h.get_by_label("3 corrected segment(s) in 1 lesson(s)");
    let report = match &studio(&h).finetune.outcome {
        Some(FineTuneOutcome::Done(r)) => r.clone(),
        other => panic!("{other:?}"),
    };
    assert_eq!((report.train_clips, report.held_out_clips), (2, 1));
    let out = models.join("finetuned-1");
    assert!(out.join("config.json").is_file() && out.join("scores.json").is_file());
    h.get_by_label("current model");
    h.get_by_label("fine-tuned");
    snapshot(&mut h, "teacher_fine_tune");
    // Whether the fine-tuned model scores better depends on the model in use: both answers
    // are gone through, the one this run did not give with its scores set by hand.
    if !report.improved() {
        assert!(h.query_by_label("Use the fine-tuned model").is_none());
        let mut better = report.clone();
        better.new.meteor = better.old.meteor + 0.01;
        h.state_mut().studio.session.finetune.outcome = Some(FineTuneOutcome::Done(better));
        h.run_steps(2);
    }
    h.get_by_label("Use the fine-tuned model").click();
    h.run_steps(2);
    assert_eq!(studio(&h).model_dir.as_deref(), Some(out.as_path()));
    h.get_by_label_contains("model: sous-default+corrections: METEOR");
    // The next start of the studio uses it.
    assert_eq!(
        sous::session::finetune::remembered_model(&models),
        Some(std::path::absolute(&out).unwrap())
    );
    // The Model menu switches back to the model the studio started with.
    h.get_by_label("Model").click();
    h.run_steps(2);
    h.get_by_label_contains("finetuned-1: sous-default+corrections");
    h.get_by_label_contains("default: sous-default: METEOR")
        .click();
    h.run_steps(2);
    assert_eq!(studio(&h).model_dir.as_deref(), Some(base.as_path()));
    assert_eq!(
        sous::session::finetune::remembered_model(&models),
        Some(std::path::absolute(&base).unwrap())
    );

    // A model that is not better cannot be used, and Discard deletes it.
    h.state_mut().studio.session.start_fine_tune();
    h.state_mut().studio.session.poll_fine_tune(Wait::UntilDone);
    h.run_steps(2);
    let mut worse = match &studio(&h).finetune.outcome {
        Some(FineTuneOutcome::Done(r)) => r.clone(),
        other => panic!("{other:?}"),
    };
    let second = models.join("finetuned-2");
    assert!(second.join("scores.json").is_file());
    worse.new.meteor = worse.new.meteor.min(worse.old.meteor);
    h.state_mut().studio.session.finetune.outcome = Some(FineTuneOutcome::Done(worse));
    h.run_steps(2);
    assert!(h.query_by_label("Use the fine-tuned model").is_none());
    h.get_by_label("Discard").click();
    h.run_steps(1);
    assert_eq!(studio(&h).model_dir.as_deref(), Some(base.as_path()));
    assert!(!second.exists());
    // Cancel stops a run and leaves nothing behind.
    let before: Vec<_> = std::fs::read_dir(&models).unwrap().collect();
    h.state_mut().studio.session.start_fine_tune();
    h.state_mut()
        .studio
        .session
        .finetune
        .job
        .as_ref()
        .unwrap()
        .cancel();
    h.state_mut().studio.session.poll_fine_tune(Wait::UntilDone);
    assert!(matches!(
        studio(&h).finetune.outcome,
        Some(FineTuneOutcome::Cancelled)
    ));
    assert_eq!(std::fs::read_dir(&models).unwrap().count(), before.len());
}

#[test]
fn the_narration_is_transcribed_into_cues_with_whisper_weights_in_the_background() {
    let dir = tempfile::tempdir().unwrap();
    let whisper = dir.path().join("whisper");
    sous::features::whisper::write_tiny_random(&whisper).unwrap();
    let lesson = dir.path().join("talk");
    std::fs::create_dir_all(&lesson).unwrap();
    std::fs::write(lesson.join("lesson.json"), r#"{"format": "sous.lesson/1"}"#).unwrap();
    let mut opts = options(&lesson, None);
    opts.whisper = Some(whisper.clone());
    let mut s = Studio::new(opts);
    s.session.teacher.microphone = Box::new(FakeMicrophone::tone(2.0, 16_000));
    let mut h = harness(s);
    h.get_by_label("Teacher").click();
    h.run_steps(2);
    h.get_by_label(&format!("Whisper: {}", whisper.display()));
    h.get_by_label("⏺ Record").click();
    h.run_steps(1);
    record_until(&mut h, 32_000);
    h.get_by_label("⏹ Stop").click();
    h.run_steps(2);
    h.get_by_label("Transcribe").click();
    h.run_steps(1);
    assert!(
        studio(&h).teacher.transcription.is_some(),
        "in the background"
    );
    h.state_mut()
        .studio
        .session
        .poll_transcription(Wait::UntilDone);
    h.run_steps(2);
    // The same cues as Whisper gives the narration file directly.
    let pcm = sous::media::audio(&lesson.join("narration.wav"), 16_000, 1).unwrap();
    let mut w =
        sous::features::whisper::Whisper::load(&whisper, &candle_core::Device::Cpu).unwrap();
    let expected = w.transcribe(&pcm).unwrap();
    if expected.is_empty() {
        h.get_by_label_contains("found no speech");
        assert!(studio(&h).doc.cues().is_none());
    } else {
        assert_eq!(studio(&h).doc.cues().unwrap().cues(), expected.as_slice());
        assert_eq!(studio(&h).doc.undo_label(), Some("transcribe"));
    }
    // Cancel stops a transcription; the cues stay as they were.
    let cues_before = studio(&h).doc.cues().cloned();
    h.get_by_label("Transcribe").click();
    h.run_steps(1);
    assert!(studio(&h).teacher.transcription.is_some());
    h.get_by_label("Cancel").click();
    h.run_steps(2);
    assert!(studio(&h).teacher.transcription.is_none());
    assert_eq!(studio(&h).doc.cues().cloned(), cues_before);
    h.get_by_label_contains("stopped transcribing");
    // A folder that is not Whisper's is refused with what a Whisper folder holds.
    h.state_mut()
        .studio
        .session
        .set_whisper_dir(dir.path().join("talk"));
    h.run_steps(1);
    h.get_all_by_label_contains("not a Whisper folder")
        .find(|n| format!("{n:?}").contains("model.safetensors"))
        .unwrap();
    assert_eq!(studio(&h).teacher.whisper_dir.as_ref(), Some(&whisper));
}

#[test]
fn the_whisper_folder_is_remembered_between_runs() {
    let dir = tempfile::tempdir().unwrap();
    let whisper = dir.path().join("whisper");
    sous::features::whisper::write_tiny_random_ct2(&whisper).unwrap();
    let settings = dir.path().join("config/settings.json");
    let (_keep, lesson) = sample_copy("cereal");
    let mut opts = options(&lesson, None);
    opts.settings_file = Some(settings.clone());
    let mut first = Session::new(opts.clone());
    assert_eq!(first.teacher.whisper_dir, None);
    first.set_whisper_dir(whisper.clone());
    assert_eq!(first.teacher.whisper_dir.as_ref(), Some(&whisper));
    drop(first);
    // The next run starts with it, in the studio and on the command line.
    let second = Session::new(opts.clone());
    assert_eq!(second.teacher.whisper_dir.as_ref(), Some(&whisper));
    assert_eq!(
        sous::settings::Settings::load(Some(&settings)).whisper_dir,
        Some(whisper.clone())
    );
    // A remembered folder that is gone is forgotten quietly.
    std::fs::remove_dir_all(&whisper).unwrap();
    let third = Session::new(opts);
    assert_eq!(third.teacher.whisper_dir, None);
}

#[test]
fn cue_edits_survive_a_crash_through_the_autosave_beside_the_subtitle_file() {
    let (_dir, lesson) = sample_copy("cereal");
    let original = std::fs::read_to_string(lesson.join("subtitles.srt")).unwrap();
    {
        let mut h = harness(Studio::new(options(&lesson, None)));
        let s = &mut h.state_mut().studio.session;
        s.teacher.selected_cue = Some(0);
        s.set_cue_text(0, "Take a bowl.".into());
        s.autosave_now();
        assert!(lesson.join("subtitles.srt.autosave").is_file());
        // Dropped without saving: a crash.
    }
    assert_eq!(
        std::fs::read_to_string(lesson.join("subtitles.srt")).unwrap(),
        original,
        "the subtitle file is untouched until the lesson is saved"
    );
    let mut h = harness(Studio::new(options(&lesson, None)));
    assert!(
        studio(&h).pending_restore.is_some(),
        "the cue edit is offered back"
    );
    h.get_by_label("Restore them").click();
    h.run_steps(1);
    assert_eq!(
        studio(&h).doc.cues().unwrap().cues()[0].text,
        "Take a bowl."
    );
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run_steps(1);
    assert!(!lesson.join("subtitles.srt.autosave").exists());
    assert!(
        std::fs::read_to_string(lesson.join("subtitles.srt"))
            .unwrap()
            .contains("Take a bowl.")
    );
}

#[test]
fn a_segment_preview_starts_where_the_segments_before_it_leave_the_kitchen() {
    // The bundled cereal lesson: segment 2 pours cereal into the bowl that segment 1 put down.
    let (_d, lesson) = bundled_sample("cereal");
    let mut opts = options(&lesson, None);
    opts.default_scene = None;
    let mut h = harness(Studio::new(opts));
    let s = studio(&h);
    assert!(
        s.rehearsal.start.is_none(),
        "segment 1 starts in the kitchen's first state"
    );
    h.state_mut().studio.session.apply(Command::Select(1));
    h.run_steps(2);
    settle(&mut h);
    let s = studio(&h);
    assert_eq!(s.doc.lesson().segments[1].steps[0].step, "pour cereal bowl");
    let start = s
        .rehearsal
        .start
        .as_ref()
        .expect("a start scene after segment 1");
    assert!(
        s.rehearsal.start_failure.is_none(),
        "{:?}",
        s.rehearsal.start_failure
    );
    let wb = s.workbench.as_ref().unwrap();
    let bowl = |scene: &sous::scene::Scene| {
        scene
            .objects
            .iter()
            .find(|o| o.class == "bowl")
            .unwrap()
            .pose
            .xyz
    };
    let (was, is) = (bowl(&wb.scene), bowl(start));
    let moved = ((was[0] - is[0]).powi(2) + (was[1] - is[1]).powi(2)).sqrt();
    assert!(moved > 0.05, "the bowl was put somewhere else ({moved} m)");
    let sim = s.rehearsal.sim.as_ref().expect("simulated");
    assert!(sim.success, "{:?}", sim.steps);
    // Back to segment 1: from the first state again; segment 2 again: found in the cache.
    h.state_mut().studio.session.apply(Command::Select(0));
    h.run_steps(2);
    settle(&mut h);
    assert!(studio(&h).rehearsal.start.is_none());
    h.state_mut().studio.session.apply(Command::Select(1));
    h.run_steps(2);
    settle(&mut h);
    assert!(studio(&h).rehearsal.sim.as_ref().unwrap().success);
}

#[test]
fn objects_are_located_from_a_photo_of_the_workbench_undone_and_redone() {
    let (dir, lesson) = sample_copy("cereal");
    // The kitchen with the bowl, the cereal and the milk moved, photographed by the workbench
    // camera.
    let mut truth = common::moved_kitchen();
    truth["robot"]["urdf"] = serde_json::json!("builtin");
    let truth_path = dir.path().join("truth.json");
    std::fs::write(&truth_path, truth.to_string()).unwrap();
    let photo = dir.path().join("photo.png");
    common::render_workbench_photo(&truth_path, &photo, &dir.path().join("photo.camera.json"));

    let answers = Rc::new(RefCell::new(vec![(Pick::LocatePhoto, photo.clone())]));
    let mut studio_ = Studio::new(options(&lesson, None));
    studio_.picker = picker(answers.clone());
    let mut h = harness(studio_);
    let bowl_at = |h: &Harness<'static, StudioApp>| {
        studio(h)
            .workbench
            .as_ref()
            .unwrap()
            .scene
            .object("bowl")
            .unwrap()
            .pose
            .xyz
    };
    assert_eq!(bowl_at(&h), [0.36, -0.3, 0.03]);
    h.get_by_label("Scene").click();
    h.run_steps(2);
    h.get_by_label("Locate objects from a photo…").click();
    settle(&mut h);
    assert!(answers.borrow().is_empty());
    assert_eq!(
        studio(&h).doc.lesson().scene.as_deref(),
        Some("photo.scene.json")
    );
    let at = bowl_at(&h);
    assert!(
        (at[0] - 0.42).abs() < 0.005 && (at[1] + 0.17).abs() < 0.005,
        "{at:?}"
    );
    let located = studio(&h).located.clone().unwrap();
    assert!(
        located.report.not_seen.is_empty(),
        "{:?}",
        located.report.not_seen
    );
    assert_eq!(located.report.objects.len(), 7);
    assert!(lesson.join("photo.scene.json").is_file());
    // The window shows the photo with the tags drawn over it.
    h.get_by_label("Objects located from photo.png");
    snapshot(&mut h, "studio_located");

    // Undo puts the lesson's scene back (and the bowl where it was); redo moves it again.
    h.get_by_label("Close").click();
    h.run_steps(2);
    assert!(studio(&h).located.is_none());
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    settle(&mut h);
    assert_eq!(studio(&h).doc.lesson().scene, None);
    assert_eq!(bowl_at(&h), [0.36, -0.3, 0.03]);
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    settle(&mut h);
    assert_eq!(
        studio(&h).doc.lesson().scene.as_deref(),
        Some("photo.scene.json")
    );
    assert!((bowl_at(&h)[0] - 0.42).abs() < 0.005);

    // A photo without its camera beside it: a message naming the file, nothing changed.
    let lone = dir.path().join("lone.png");
    std::fs::copy(&photo, &lone).unwrap();
    h.state_mut()
        .studio
        .session
        .apply(Command::LocateObjects(lone));
    let last = studio(&h).notices.items().last().unwrap().text.clone();
    assert!(
        last.contains("lone.png: no camera beside the photo"),
        "{last}"
    );
    assert_eq!(
        studio(&h).doc.lesson().scene.as_deref(),
        Some("photo.scene.json")
    );
}
