//! AprilTags: detecting the tags in the workbench camera's 1920x1080 picture of the bundled
//! kitchen (12 tags) with their poses, and locating the kitchen's objects from it (detection,
//! the camera's pose, every object's fit). The picture is rendered first (skipped without a
//! GPU adapter, software or not).

use std::path::{Path, PathBuf};

use criterion::{Criterion, criterion_group, criterion_main};
use sous::motion::robot::Robot;
use sous::render::{CameraPreset, Renderer, RobotVisuals, frame_for, initial_state};
use sous::scene::{Scene, TagFamily};
use sous::steps::Vocabulary;
use sous::tags::{Detector, locate};

fn bench_tags(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/kitchen.json");
    let scene = Scene::load(&path, &Vocabulary::epic100()).expect("the bundled kitchen");
    let robot = Robot::load(&scene.robot_urdf(&path).expect("a URDF"), &[]).expect("the arm");
    let mut renderer = match Renderer::new_headless() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("tag benchmarks skipped: {e}");
            return;
        }
    };
    let camera = CameraPreset::Workbench.camera(&scene);
    let (w, h) = (1920, 1080);
    let state = initial_state(&scene, &robot).expect("the home configuration");
    let (frame, _) = frame_for(&scene, &robot, &RobotVisuals::new(&robot), &state, camera);
    let rgba = renderer.render_rgba(&frame, w, h).expect("a frame");
    let gray = image::DynamicImage::ImageRgba8(rgba).into_luma8();
    let model = camera.model(w, h);
    let mut detector = Detector::new(&[TagFamily::Tag36h11]).expect("a detector");
    let size = |_: TagFamily, _: u32| Some(0.05);
    let found = detector
        .detect(&gray, Some(&model), &size)
        .expect("detections");
    eprintln!("{} tags in the workbench picture", found.len());

    let mut g = c.benchmark_group("tags");
    g.sample_size(20);
    g.bench_function("detect_1920x1080_with_poses", |b| {
        b.iter(|| {
            detector
                .detect(&gray, Some(&model), &size)
                .expect("detections")
        })
    });
    g.bench_function("locate_kitchen_1920x1080", |b| {
        b.iter(|| {
            locate(&scene, &path, &gray, Path::new("workbench.png"), &model).expect("located")
        })
    });
    g.finish();
}

criterion_group!(benches, bench_tags);
criterion_main!(benches);
