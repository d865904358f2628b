//! The step planner on the bundled kitchen: the three paper tasks give valid joint
//! trajectories; steps the robot cannot do are reported with their index and reason.

mod common;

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
fn fill_pours_its_second_noun_into_its_first_as_epic_annotates_it() {
    let (robot, scene, skills, vocab) = kitchen();
    let plan = |text: &str| {
        plan_text(
            &robot,
            &scene,
            &skills,
            &vocab,
            text,
            PlanOptions::default(),
        )
        .unwrap()
    };
    let pour = plan("put bowl, pour cereal bowl");
    let fill = plan("put bowl, fill bowl cereal");
    assert!(pour.success && fill.success, "{:?}", fill.steps);
    let calls = |p: &Plan| -> Vec<(String, String, Option<String>)> {
        p.skill_calls
            .iter()
            .map(|c| (c.skill.clone(), c.object.clone(), c.target.clone()))
            .collect()
    };
    assert_eq!(calls(&fill), calls(&pour));
    let alone = plan("fill bowl");
    assert!(
        alone.steps[0]
            .reason
            .as_deref()
            .is_some_and(|r| r.contains("fill needs what to fill it with")),
        "{:?}",
        alone.steps
    );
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
        .unwrap()
        .to_string();
    assert!(
        err.contains("joint 'joint4'") && err.contains("spherical"),
        "{err}"
    );
}

#[test]
fn an_exported_trajectory_reads_back_in_the_ros_2_tools_value_for_value() {
    let (robot, scene, skills, vocab) = kitchen();
    let steps = &scene.task("cereal").unwrap().steps;
    let plan = plan_text(
        &robot,
        &scene,
        &skills,
        &vocab,
        steps,
        PlanOptions::default(),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let plan_file = dir.path().join("plan.json");
    std::fs::write(&plan_file, serde_json::to_string(&plan).unwrap()).unwrap();
    let out = dir.path().join("robot");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let run = std::process::Command::new(assert_cmd::cargo::cargo_bin!("sous"))
        .args(["export", "trajectory", "--json", "--plan"])
        .arg(&plan_file)
        .arg("--urdf")
        .arg(root.join("assets/robots/sous_arm.urdf"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let exported: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("joint_trajectory.json")).unwrap())
            .unwrap();
    let ours = &exported["message"];
    // The MCAP project's own reader and CDR decoder, and PyYAML on the ros2 topic pub YAML.
    let read = common::python::run_reference(
        "mcap_read.py",
        &serde_json::json!({
            "mcap": out.join("trajectory.mcap"),
            "yaml": out.join("joint_trajectory.yaml"),
        }),
    );
    assert_eq!(read["profile"], "ros2");
    let messages = read["messages"].as_array().unwrap();
    assert_eq!(messages[0]["topic"], "/joint_trajectory");
    assert_eq!(
        &messages[0]["message"], ours,
        "the MCAP message equals the JSON, value for value"
    );
    assert_eq!(
        &read["yaml"], ours,
        "the YAML equals the JSON, value for value"
    );
    // rosbags, a reader of its own, with the message types the file defines: the same
    // messages, value for value.
    let other = common::python::run_reference(
        "rosbags_read.py",
        &serde_json::json!({ "mcap": out.join("trajectory.mcap") }),
    );
    assert_eq!(
        other["connections"],
        serde_json::json!([
            {"topic": "/joint_trajectory", "msgtype": "trajectory_msgs/msg/JointTrajectory"},
            {"topic": "/gripper_command", "msgtype": "control_msgs/msg/GripperCommand"},
        ])
    );
    let theirs = other["messages"].as_array().unwrap();
    assert_eq!(theirs.len(), messages.len());
    for (a, b) in theirs.iter().zip(messages) {
        assert_eq!(
            (&a["topic"], &a["log_time"], &a["message"]),
            (&b["topic"], &b["log_time"], &b["message"])
        );
    }
    let gripper: Vec<&serde_json::Value> = messages[1..].iter().map(|m| &m["message"]).collect();
    let commands = exported["gripper"]["commands"].as_array().unwrap();
    assert_eq!(gripper.len(), commands.len());
    for (m, c) in messages[1..].iter().zip(commands) {
        assert_eq!(m["topic"], "/gripper_command");
        assert_eq!(m["message"]["position"], c["position"]);
    }
    // The cereal task closes the gripper on the bowl, the cereal and the milk.
    let closes = commands
        .windows(2)
        .filter(|w| w[1]["position"].as_f64().unwrap() < w[0]["position"].as_f64().unwrap());
    assert_eq!(closes.count(), 3);
    // The arm's joint names from the URDF (the fingers are the gripper's commands, which an
    // arm controller would refuse), the root link as the frame, time running forward, at
    // rest at both ends, and speeds within the URDF's velocity limits.
    let arm: Vec<usize> = robot
        .active_joints()
        .iter()
        .copied()
        .filter(|&j| !robot.joints[j].name.starts_with("finger"))
        .collect();
    let names: Vec<&str> = arm.iter().map(|&j| robot.joints[j].name.as_str()).collect();
    assert_eq!(names.len(), 7);
    assert_eq!(ours["joint_names"], serde_json::json!(names));
    assert_eq!(plan.gripper_joints, ["finger_joint1"]);
    assert_eq!(
        ours["header"]["frame_id"],
        robot.links[robot.root.unwrap()].name
    );
    // Without --urdf the frame is the root link of the robot the plan was made for, as the
    // studio's export writes it.
    let bare = dir.path().join("bare");
    let run = std::process::Command::new(assert_cmd::cargo::cargo_bin!("sous"))
        .args(["export", "trajectory", "--plan"])
        .arg(&plan_file)
        .arg("--out")
        .arg(&bare)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let bare: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(bare.join("joint_trajectory.json")).unwrap())
            .unwrap();
    assert_eq!(
        bare["message"]["header"]["frame_id"],
        ours["header"]["frame_id"]
    );
    let points = ours["points"].as_array().unwrap();
    assert_eq!(points.len(), plan.trajectory.len());
    let nanos = |p: &serde_json::Value| {
        p["time_from_start"]["sec"].as_i64().unwrap() * 1_000_000_000
            + p["time_from_start"]["nanosec"].as_i64().unwrap()
    };
    assert!(points.windows(2).all(|w| nanos(&w[1]) > nanos(&w[0])));
    for end in [&points[0], points.last().unwrap()] {
        assert!(
            end["velocities"]
                .as_array()
                .unwrap()
                .iter()
                .all(|v| v == 0.0)
        );
    }
    for (c, &j) in arm.iter().enumerate() {
        let Some(limit) = robot.joints[j].velocity_limit else {
            continue;
        };
        let fastest = points
            .iter()
            .map(|p| p["velocities"][c].as_f64().unwrap().abs())
            .fold(0.0, f64::max);
        assert!(fastest <= limit * 1.01, "{}: {fastest} > {limit}", names[c]);
        assert!(
            fastest > 0.0 || names[c].starts_with("finger"),
            "{} never moves",
            names[c]
        );
    }
    // A URDF whose joints are not the plan's is refused, naming both.
    let other = dir.path().join("other.urdf");
    std::fs::write(
        &other,
        "<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/><joint name=\"q\" type=\"continuous\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 0 1\"/></joint></robot>",
    )
    .unwrap();
    let refused = std::process::Command::new(assert_cmd::cargo::cargo_bin!("sous"))
        .args(["export", "trajectory", "--plan"])
        .arg(&plan_file)
        .arg("--urdf")
        .arg(&other)
        .arg("--out")
        .arg(dir.path().join("no"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the plan moves joints [joint1") && err.contains("has [q]"),
        "{err}"
    );
}

#[test]
fn every_exported_trajectory_keeps_the_arms_velocity_acceleration_and_jerk_limits() {
    use sous::motion::ros::JointTrajectory;
    use sous::motion::timing::derivative;
    let (robot, scene, skills, vocab) = kitchen();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // The kitchen's tasks, and the sample lessons' steps (the bundled model's) as a whole.
    let mut cases: Vec<(String, String)> = scene
        .tasks
        .iter()
        .map(|t| (format!("task {}", t.name), t.steps.clone()))
        .collect();
    for name in ["cereal", "coffee", "drinks"] {
        let lesson =
            sous::lesson::LoadedLesson::load(&root.join("assets/lessons").join(name)).unwrap();
        let steps: Vec<String> = lesson
            .lesson
            .segments
            .iter()
            .map(sous::lesson::Segment::steps_text)
            .filter(|s| !s.is_empty())
            .collect();
        cases.push((format!("lesson {name}"), steps.join(", ")));
    }
    // The Franka Panda's published limits, which the bundled kitchen's robot section gives.
    let panda_acc = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];
    let panda_jerk = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0];
    for (case, steps) in &cases {
        let plan = plan_text(
            &robot,
            &scene,
            &skills,
            &vocab,
            steps,
            PlanOptions::default(),
        )
        .unwrap_or_else(|e| panic!("{case}: {e}"));
        let msg = JointTrajectory::from_plan(&plan, &plan.frame_id);
        assert_eq!(msg.joint_names.len(), 7, "{case}: the arm's joints only");
        let t: Vec<f64> = msg
            .points
            .iter()
            .map(|p| f64::from(p.time_from_start.sec) + f64::from(p.time_from_start.nanosec) * 1e-9)
            .collect();
        for (c, name) in msg.joint_names.iter().enumerate() {
            let j = robot.joints.iter().position(|x| &x.name == name).unwrap();
            let v_max = robot.joints[j].velocity_limit.unwrap();
            let v: Vec<f64> = msg.points.iter().map(|p| p.velocities[c]).collect();
            let a: Vec<f64> = msg.points.iter().map(|p| p.accelerations[c]).collect();
            let jerk = derivative(&t, &a);
            let worst = |x: &[f64]| x.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            // The times in the message are rounded to the nanosecond: a hair of room.
            assert!(
                worst(&v) <= v_max * 1.001,
                "{case}: {name} at {} rad/s",
                worst(&v)
            );
            assert!(
                worst(&a) <= panda_acc[c] * 1.001,
                "{case}: {name} at {} rad/s^2 (limit {})",
                worst(&a),
                panda_acc[c]
            );
            assert!(
                worst(&jerk) <= panda_jerk[c] * 1.001,
                "{case}: {name} at {} rad/s^3 (limit {})",
                worst(&jerk),
                panda_jerk[c]
            );
        }
    }
    // A scene's limits that are not numbers a robot could have are refused, naming the field.
    let text = std::fs::read_to_string(root.join("assets/scenes/kitchen.json")).unwrap();
    let bad = text.replace("\"max_acceleration\": 7.5", "\"max_acceleration\": -1");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("scene.json");
    std::fs::write(&file, bad).unwrap();
    let err = Scene::load(&file, &vocab).unwrap_err().to_string();
    assert!(
        err.contains("robot.joint_limits.joint2.max_acceleration"),
        "{err}"
    );
}
