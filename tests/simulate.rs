//! The simulator on the bundled kitchen: the three paper tasks succeed with their correct
//! steps, a plan that leaves a step out fails its task with the reason, and a run is the same
//! for the same seed.

use std::path::{Path, PathBuf};

use sous::motion::planner::{Plan, PlanOptions, plan_text};
use sous::motion::robot::Robot;
use sous::motion::skills::SkillLibrary;
use sous::scene::Scene;
use sous::sim::{SimOptions, StateRecord, simulate};
use sous::steps::Vocabulary;

struct Kitchen {
    path: PathBuf,
    scene: Scene,
    robot: Robot,
    skills: SkillLibrary,
    vocab: Vocabulary,
}

fn kitchen() -> Kitchen {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/kitchen.json");
    let vocab = Vocabulary::epic100();
    let scene = Scene::load(&path, &vocab).unwrap();
    let robot = Robot::load(&scene.robot_urdf(&path).unwrap(), &[]).unwrap();
    Kitchen {
        path,
        scene,
        robot,
        skills: SkillLibrary::bundled().unwrap(),
        vocab,
    }
}

impl Kitchen {
    fn plan(&self, steps: &str) -> Plan {
        plan_text(
            &self.robot,
            &self.scene,
            &self.skills,
            &self.vocab,
            steps,
            PlanOptions::default(),
        )
        .unwrap()
    }
}

/// Plans a task's correct steps and simulates them; the task must succeed, every step too.
fn task_succeeds(task: &str) -> sous::sim::SimReport {
    let k = kitchen();
    assert!(
        sous::motion::workbench::warnings(&k.scene, &k.robot).is_empty(),
        "{:?}",
        sous::motion::workbench::warnings(&k.scene, &k.robot)
    );
    let plan = k.plan(&k.scene.task(task).unwrap().steps);
    assert!(plan.success, "{task}: {:?}", plan.steps);
    let report = simulate(
        &k.scene,
        &k.robot,
        &plan,
        Some(task),
        &SimOptions::default(),
        None,
    )
    .unwrap();
    assert!(report.success, "{task}: {report:#?}");
    assert_eq!(report.task.as_deref(), Some(task));
    assert!(
        report.steps.iter().all(|s| s.success),
        "{task}: {:?}",
        report.steps
    );
    assert!(report.goals.iter().all(|g| g.success));
    assert!(report.warnings.is_empty(), "{task}: {:?}", report.warnings);
    // 240 Hz over the plan, the settling before it and the rest after it.
    let expected = ((plan.duration_secs() + 0.5 + 1.5) * 240.0).round() as usize;
    assert!(report.physics_steps.abs_diff(expected) <= 2);
    report
}

#[test]
fn the_cereal_task_succeeds() {
    let report = task_succeeds("cereal");
    let cereal = &report.particles["cereal"];
    assert_eq!(cereal.count, 120);
    assert!(cereal.inside["bowl"] >= 60, "{cereal:?}");
    assert!(report.particles["milk"].inside["bowl"] >= 60);
    let k = kitchen();
    let bowl = report.objects.iter().find(|o| o.name == "bowl").unwrap();
    let region = k.scene.region("workbench").unwrap().area();
    assert!(region.contains(bowl.xyz) && bowl.at_rest, "{bowl:?}");
}

#[test]
fn the_coffee_task_succeeds() {
    let report = task_succeeds("coffee");
    assert!(report.particles["coffee"].inside["cup"] >= 40);
}

#[test]
fn the_drinks_task_succeeds() {
    let report = task_succeeds("drinks");
    for juice in ["juice:orange", "juice:apple"] {
        let o = report.objects.iter().find(|o| o.name == juice).unwrap();
        assert!(o.moved_m > 0.3, "{o:?}");
    }
}

#[test]
fn a_plan_without_the_cereal_pour_fails_the_cereal_task_with_the_reason() {
    let k = kitchen();
    let plan = k.plan("put bowl, pour milk bowl");
    let report = simulate(
        &k.scene,
        &k.robot,
        &plan,
        Some("cereal"),
        &SimOptions::default(),
        None,
    )
    .unwrap();
    assert!(!report.success);
    // The steps it has still work ...
    assert!(report.steps.iter().all(|s| s.success), "{:?}", report.steps);
    // ... but the goal of the missing step is not met, and says why.
    let failed: Vec<_> = report.goals.iter().filter(|g| !g.success).collect();
    assert_eq!(failed.len(), 1, "{:?}", report.goals);
    assert_eq!(failed[0].goal, "50 % of the cereal poured into the bowl");
    let reason = failed[0].reason.as_deref().unwrap();
    assert!(
        reason.starts_with("0 of 120 particles of the cereal are in the bowl"),
        "{reason}"
    );
    assert_eq!(report.particles["cereal"].left_in_source, 120);
}

#[test]
fn a_run_is_the_same_for_a_seed_and_the_record_reads_back() {
    let k = kitchen();
    let plan = k.plan("pour coffee cup");
    let options = SimOptions {
        particles: Some(30),
        ..SimOptions::default()
    };
    let run = |options: &SimOptions| {
        let mut record = Vec::new();
        let report = simulate(&k.scene, &k.robot, &plan, None, options, Some(&mut record)).unwrap();
        (report, record)
    };
    let (a, record_a) = run(&options);
    let (b, record_b) = run(&options);
    assert_eq!(a, b);
    assert!(record_a == record_b, "the records differ");
    assert!(a.success, "{a:#?}");
    assert_eq!(a.particles["coffee"].count, 30);
    let (_, record_c) = run(&SimOptions { seed: 8, ..options });
    assert!(
        record_a != record_c,
        "another seed starts the particles elsewhere"
    );

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("states.jsonl");
    std::fs::write(&path, &record_a).unwrap();
    let record = StateRecord::load(&path).unwrap();
    assert_eq!(record.header.joints, plan.joints);
    // 30 states a second over the plan and the 1.5 s after it.
    let expected = ((plan.duration_secs() + 1.5) * 30.0) as usize;
    assert!(
        record.states.len().abs_diff(expected) <= 2,
        "{}",
        record.states.len()
    );
    let mid = record.at(0.5 * plan.duration_secs());
    assert!((mid.t - 0.5 * plan.duration_secs()).abs() <= 1.0 / 30.0);
    assert_eq!(mid.objects.len(), k.scene.objects.len());
    assert_eq!(mid.particles[0].positions.len(), 30);
    let _ = &k.path;
}

#[test]
fn every_segment_of_the_bundled_lessons_succeeds_from_where_the_segments_before_leave_the_kitchen()
{
    use sous::sim::lesson::{run_segment, start_of_segment};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let vocab = sous::steps::Vocabulary::epic100();
    let skills = sous::motion::skills::SkillLibrary::bundled().unwrap();
    for name in ["cereal", "coffee", "drinks"] {
        let lesson =
            sous::lesson::LoadedLesson::load(&root.join("assets/lessons").join(name)).unwrap();
        let scene_path = lesson.scene_path().unwrap();
        let scene = sous::scene::Scene::load(&scene_path, &vocab).unwrap();
        let robot = sous::motion::workbench::load_robot(&scene, &scene_path).unwrap();
        // The task's correct steps, one a segment as the sample lessons are cut.
        let task = scene.task(name).unwrap();
        let segments: Vec<String> = task
            .steps
            .split(',')
            .map(|s| s.trim().to_string())
            .collect();
        assert_eq!(segments.len(), lesson.lesson.segments.len(), "{name}");
        let options = sous::sim::SimOptions::default();
        for n in 0..segments.len() {
            let start = start_of_segment(&scene, &robot, &skills, &vocab, &segments, n, &options);
            assert!(
                start.failure.is_none(),
                "{name} segment {n}: {:?}",
                start.failure
            );
            run_segment(
                &start.scene,
                &robot,
                &skills,
                &vocab,
                &segments[n],
                &options,
            )
            .unwrap_or_else(|e| panic!("{name} segment {n} ({}): {e}", segments[n]));
        }
        // From the kitchen's first state instead, the second step of the cereal task fails:
        // the bowl is not where it will have been put.
        if name == "cereal" {
            assert!(run_segment(&scene, &robot, &skills, &vocab, &segments[1], &options).is_err());
        }
    }
}

#[test]
fn plan_and_simulate_take_a_lesson_segment_from_where_the_earlier_ones_leave_the_kitchen() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let lesson = root.join("assets/lessons/cereal");
    let dir = tempfile::tempdir().unwrap();
    let sous = || std::process::Command::new(assert_cmd::cargo::cargo_bin!("sous"));
    let out = sous()
        .args(["simulate", "--json", "--segment", "3", "--lesson"])
        .arg(&lesson)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["success"], true, "{report}");
    assert_eq!(report["steps"][0]["step"], "pour milk bowl");
    let plan = dir.path().join("plan.json");
    let out = sous()
        .args(["plan", "--segment", "2", "--lesson"])
        .arg(&lesson)
        .arg("--out")
        .arg(&plan)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(plan.is_file());
    let out = sous()
        .args(["simulate", "--segment", "4", "--lesson"])
        .arg(&lesson)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("has 3 segments (1 to 3)"));
    // Segments are numbered from 1, as `sous lesson info` lists them and the studio shows them.
    let out = sous()
        .args(["plan", "--segment", "0", "--out", "x.json", "--lesson"])
        .arg(&lesson)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("numbered from 1"));
    let info = sous()
        .args(["lesson", "info"])
        .arg(&lesson)
        .output()
        .unwrap();
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(info.contains("  1.    0.00-10.00"), "{info}");
}
