//! Motion benchmarks: a 7-dof DMP fit plus a 1000-step rollout, a Cartesian DMP rollout of
//! 1000 steps, and one IK solve of the bundled arm; movement_primitives does the same DMP work
//! in the same run (its own timing, interpreter start-up excluded) when the reference Python
//! of scripts/setup is there.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use sous::motion::dmp::{CartesianDmp, Dmp, FitOptions, Trajectory, quat_exp};
use sous::motion::planner::{PlanOptions, plan_text};
use sous::motion::robot::{GRASP_FRAME, IkOptions, Robot};
use sous::motion::skills::SkillLibrary;
use sous::scene::Scene;
use sous::steps::Vocabulary;

fn demo_7d() -> Trajectory {
    let times: Vec<f64> = (0..=100).map(|i| i as f64 / 100.0).collect();
    let rows = times
        .iter()
        .map(|&t| {
            (0..7)
                .map(|d| ((d + 1) as f64 * t).sin() + 0.1 * d as f64)
                .collect()
        })
        .collect();
    Trajectory {
        names: (0..7).map(|d| format!("q{d}")).collect(),
        times,
        rows,
    }
}

fn demo_pose() -> Trajectory {
    let times: Vec<f64> = (0..=100).map(|i| i as f64 / 100.0).collect();
    let rows = times
        .iter()
        .map(|&t| {
            let q = quat_exp(&[0.2 * t, -0.4 * t, 1.2 * t]);
            vec![
                0.4 + 0.2 * t,
                0.1 * (4.0 * t).sin(),
                0.3 + 0.15 * t * t,
                q[0],
                q[1],
                q[2],
                q[3],
            ]
        })
        .collect();
    let names = ["x", "y", "z", "qw", "qx", "qy", "qz"]
        .map(String::from)
        .to_vec();
    Trajectory { names, times, rows }
}

fn reference_python() -> Option<PathBuf> {
    let p = std::env::var("SOUS_PYREF_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|_| Path::new(env!("CARGO_MANIFEST_DIR")).join("target/pyref/bin/python"));
    p.exists().then_some(p)
}

/// movement_primitives' own time for `iters` repetitions.
fn python_time(python: &Path, what: &str, iters: u64) -> Duration {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/dmp_bench.py");
    let out = Command::new(python)
        .arg(script)
        .arg(what)
        .arg(iters.to_string())
        .output()
        .expect("run the reference python");
    assert!(
        out.status.success(),
        "dmp_bench.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let secs: f64 = String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .expect("seconds");
    Duration::from_secs_f64(secs)
}

fn bench(c: &mut Criterion) {
    let demo = demo_7d();
    let pose = demo_pose();
    let options = FitOptions::default();
    let mut g = c.benchmark_group("dmp");
    g.bench_function("sous_fit_rollout_7d_1000_steps", |b| {
        b.iter(|| {
            let dmp = Dmp::fit(&demo, 20, &options).unwrap();
            dmp.rollout(&dmp.start, &dmp.goal, 1.0, 0.001).unwrap()
        })
    });
    let cartesian = CartesianDmp::fit(&pose, 20, &options).unwrap();
    g.bench_function("sous_cartesian_rollout_1000_steps", |b| {
        b.iter(|| {
            cartesian
                .rollout(&cartesian.start, &cartesian.goal, 1.0, 0.001)
                .unwrap()
        })
    });
    if let Some(python) = reference_python() {
        g.sample_size(10);
        g.bench_function("movement_primitives_fit_rollout_7d_1000_steps", |b| {
            b.iter_custom(|iters| python_time(&python, "fit_rollout_7d", iters))
        });
        g.bench_function("movement_primitives_cartesian_rollout_1000_steps", |b| {
            b.iter_custom(|iters| python_time(&python, "cartesian_rollout", iters))
        });
    } else {
        eprintln!("target/pyref not found (run scripts/setup): measuring sous only");
    }
    g.finish();

    let arm = Robot::bundled_arm();
    let link = arm.link(GRASP_FRAME).unwrap();
    let seed: Vec<f64> = arm
        .active_joints()
        .iter()
        .map(|&j| arm.joints[j].limits.map_or(0.0, |(lo, hi)| 0.5 * (lo + hi)))
        .collect();
    let q = [0.4, -0.3, 0.2, -2.1, 0.3, 1.9, 0.5, 0.02];
    let target = arm.forward(&q)[link];
    c.bench_function("ik_bundled_arm_one_solve", |b| {
        b.iter(|| {
            arm.inverse(
                link,
                &Vector3::zeros(),
                &target,
                &seed,
                &IkOptions::default(),
            )
        })
    });
}

fn bench_planning(c: &mut Criterion) {
    let vocab = Vocabulary::epic100();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/kitchen.json");
    let scene = Scene::load(&path, &vocab).unwrap();
    let robot = Robot::load(&scene.robot_urdf(&path).unwrap(), &[]).unwrap();
    let skills = SkillLibrary::bundled().unwrap();
    let steps = scene.task("cereal").unwrap().steps.clone();
    let mut g = c.benchmark_group("planner");
    g.sample_size(10);
    g.bench_function("plan_cereal_task", |b| {
        b.iter(|| {
            plan_text(
                &robot,
                &scene,
                &skills,
                &vocab,
                &steps,
                PlanOptions::default(),
            )
            .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench, bench_planning);
criterion_main!(benches);
