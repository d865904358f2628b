//! Simulator benchmarks: the whole cereal task (plan already made: 240 Hz physics with the
//! arm, eight objects and 520 particles, success checks), and a short plan (take the cup)
//! where the particles rest in their containers. Throughput is physics steps per second.

use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sous::motion::planner::{PlanOptions, plan_text};
use sous::motion::robot::Robot;
use sous::motion::skills::SkillLibrary;
use sous::scene::Scene;
use sous::sim::{SimOptions, simulate};
use sous::steps::Vocabulary;

fn bench(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/kitchen.json");
    let vocab = Vocabulary::epic100();
    let scene = Scene::load(&path, &vocab).expect("the bundled kitchen");
    let robot = Robot::load(&scene.robot_urdf(&path).expect("a robot"), &[]).expect("the arm");
    let skills = SkillLibrary::bundled().expect("the bundled skills");
    let mut g = c.benchmark_group("sim");
    g.sample_size(10);
    for (name, steps, task) in [
        (
            "cereal_task",
            "put bowl, pour cereal bowl, pour milk bowl",
            Some("cereal"),
        ),
        ("take_cup", "take cup", None),
    ] {
        let plan = plan_text(
            &robot,
            &scene,
            &skills,
            &vocab,
            steps,
            PlanOptions::default(),
        )
        .expect("the plan");
        let options = SimOptions::default();
        let report = simulate(&scene, &robot, &plan, task, &options, None).expect("a run");
        assert!(report.success, "{name}: {report:?}");
        eprintln!(
            "{name}: {} physics steps for {:.1} s of plan",
            report.physics_steps, report.duration_secs
        );
        g.throughput(Throughput::Elements(report.physics_steps as u64));
        g.bench_function(name, |b| {
            b.iter(|| simulate(&scene, &robot, &plan, task, &options, None).expect("a run"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
