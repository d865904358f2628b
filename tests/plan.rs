//! The step planner on the bundled kitchen: the three paper tasks give valid joint
//! trajectories; steps the robot cannot do are reported with their index and reason.

use std::path::{Path, PathBuf};

use sous::motion::planner::{Plan, PlanOptions, plan_text};
use sous::motion::robot::Robot;
use sous::motion::skills::SkillLibrary;
use sous::scene::Scene;
use sous::steps::Vocabulary;

fn kitchen() -> (Robot, Scene, SkillLibrary, Vocabulary) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let vocab = Vocabulary::epic100();
    let path: PathBuf = root.join("assets/scenes/kitchen.json");
    let scene = Scene::load(&path, &vocab).unwrap();
    let robot = Robot::load(&scene.robot_urdf(&path).unwrap(), &[]).unwrap();
    (robot, scene, SkillLibrary::bundled().unwrap(), vocab)
}

fn check_trajectory(robot: &Robot, plan: &Plan) {
    assert!(plan.trajectory.len() > 100);
    let limits: Vec<(f64, f64)> = robot
        .active_joints()
        .iter()
        .map(|&j| robot.joints[j].limits.unwrap())
        .collect();
    for w in plan.trajectory.windows(2) {
        assert!(w[1].t > w[0].t - 1e-9, "time runs forward");
        for (c, (a, b)) in w[0].q.iter().zip(&w[1].q).enumerate() {
            assert!(
                (a - b).abs() < 0.2,
                "joint {c} jumps by {} at t = {}",
                (a - b).abs(),
                w[1].t
            );
        }
    }
    for s in &plan.trajectory {
        for (v, (lo, hi)) in s.q.iter().zip(&limits) {
            assert!(*lo - 1e-9 <= *v && *v <= *hi + 1e-9);
        }
    }
}

#[test]
fn the_three_paper_tasks_plan() {
    let (robot, scene, skills, vocab) = kitchen();
    for task in ["cereal", "coffee", "drinks"] {
        let steps = &scene.task(task).unwrap().steps;
        let plan = plan_text(
            &robot,
            &scene,
            &skills,
            &vocab,
            steps,
            PlanOptions::default(),
        )
        .unwrap();
        assert!(plan.success, "{task}: {:?}", plan.steps);
        check_trajectory(&robot, &plan);
        assert!(
            plan.warnings.is_empty(),
            "{task}: the retimed trajectory keeps every velocity limit: {:?}",
            plan.warnings
        );
        println!(
            "{task}: {} skill calls, {:.1} s, {} samples, warnings {:?}",
            plan.skill_calls.len(),
            plan.trajectory.last().unwrap().t,
            plan.trajectory.len(),
            plan.warnings
        );
    }
}

#[test]
fn impossible_steps_are_reported_not_dropped() {
    let (robot, scene, skills, vocab) = kitchen();
    let plan = plan_text(
        &robot,
        &scene,
        &skills,
        &vocab,
        "take bowl, wash bowl, pour sugar cup, put bowl",
        PlanOptions::default(),
    )
    .unwrap();
    assert!(!plan.success);
    let reasons: Vec<(usize, bool, Option<&str>)> = plan
        .steps
        .iter()
        .map(|s| (s.index, s.ok, s.reason.as_deref()))
        .collect();
    assert!(reasons[0].1);
    assert!(
        reasons[1]
            .2
            .unwrap()
            .contains("no skill for the verb 'wash'"),
        "{reasons:?}"
    );
    assert!(
        reasons[2].2.unwrap().contains("no sugar in the scene"),
        "{reasons:?}"
    );
    assert!(reasons[3].1, "{reasons:?}");
}

#[test]
fn steps_of_the_whole_epic_vocabulary_say_before_planning_whether_the_arm_can_perform_them() {
    let (_, scene, skills, vocab) = kitchen();
    let why = |text: &str| {
        let step = sous::steps::Step::parse(text, &vocab).unwrap();
        sous::motion::planner::unperformable(&skills, &scene, &step)
    };
    // Valid EPIC steps, but no skill or no object for them.
    assert_eq!(
        why("peel potato").as_deref(),
        Some("the arm has no skill for the verb 'peel'")
    );
    assert_eq!(
        why("take celery").as_deref(),
        Some("no celery in the scene")
    );
    // What the kitchen and the skills cover.
    assert_eq!(why("take bowl"), None);
    assert_eq!(why("pour milk bowl"), None);
}

#[test]
fn an_arm_whose_chain_holds_a_joint_sous_cannot_plan_with_is_refused_naming_it() {
    let (_, scene, skills, _) = kitchen();
    // The bundled arm with its fourth joint made a ball joint (pybullet's `spherical`).
    let urdf = sous::motion::robot::BUNDLED_ARM_URDF.replace(
        "<joint name=\"joint4\" type=\"revolute\">",
        "<joint name=\"joint4\" type=\"spherical\">",
    );
    assert_ne!(urdf, sous::motion::robot::BUNDLED_ARM_URDF);
    let robot = Robot::from_urdf_str(&urdf, Path::new("arm.urdf"), Path::new("."), &[]).unwrap();
    assert_eq!(
        robot.dof(),
        7,
        "loaded, with the ball joint left out of the configuration"
    );
    let err = sous::motion::planner::Planner::new(&robot, &scene, &skills, PlanOptions::default())
        .err()
        .unwrap();
    assert!(
        err.contains("joint 'joint4'") && err.contains("spherical"),
        "{err}"
    );
}
