//! Renderer benchmarks: one warm offscreen 1280x720 frame of the bundled kitchen (draw and
//! read back), and a 60-frame 640x360 video (draw, read back and encode with ffmpeg; skipped
//! when ffmpeg is missing). Numbers depend on the adapter: it is printed first, with whether
//! the C heap is kept as the sous commands keep it.

use std::path::PathBuf;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sous::motion::robot::Robot;
use sous::render::{
    CameraPreset, FrameDesc, Renderer, RobotVisuals, VideoWriter, frame_for, initial_state,
};
use sous::scene::Scene;
use sous::steps::Vocabulary;

fn kitchen_frame() -> FrameDesc {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/kitchen.json");
    let scene = Scene::load(&path, &Vocabulary::epic100()).expect("the bundled kitchen");
    let urdf = scene
        .robot_urdf(&path)
        .expect("the kitchen names its robot");
    let robot = Robot::load(&urdf, &[]).expect("the bundled arm");
    let visuals = RobotVisuals::new(&robot);
    let state = initial_state(&scene, &robot).expect("the home configuration");
    frame_for(
        &scene,
        &robot,
        &visuals,
        &state,
        CameraPreset::Front.camera(&scene),
    )
    .0
}

fn bench_render(c: &mut Criterion) {
    // As every sous command does first (render::heap); `MALLOC_TRIM_THRESHOLD_=131072`
    // measures glibc's default instead.
    let kept = sous::render::heap::keep_c_heap();
    eprintln!("glibc heap kept (render::heap): {kept}");
    let mut renderer = match Renderer::new_headless() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("render benchmarks skipped: {e}");
            return;
        }
    };
    eprintln!(
        "adapter: {} ({}x MSAA)",
        renderer.adapter_info(),
        renderer.sample_count()
    );
    let frame = kitchen_frame();
    // Warm: targets made and meshes uploaded before timing.
    renderer
        .render_rgba(&frame, 1280, 720)
        .expect("a kitchen frame");
    c.bench_function("render/kitchen_1280x720", |b| {
        b.iter(|| {
            renderer
                .render_rgba(&frame, 1280, 720)
                .expect("a kitchen frame")
        })
    });

    let dir = tempfile::tempdir().expect("a temporary folder");
    let out = dir.path().join("bench.mp4");
    if let Err(e) = VideoWriter::create(&out, 640, 360, 30.0) {
        eprintln!("video benchmark skipped: {e}");
        return;
    }
    let mut group = c.benchmark_group("video");
    group.sample_size(10);
    group.throughput(Throughput::Elements(60));
    group.bench_function("60_frames_640x360", |b| {
        b.iter(|| {
            let mut video = VideoWriter::create(&out, 640, 360, 30.0).expect("ffmpeg starts");
            let mut f = frame.clone();
            for i in 0..60 {
                f.camera.yaw_deg = i as f64;
                let img = renderer.render_rgba(&f, 640, 360).expect("a kitchen frame");
                video.write_frame(&img).expect("ffmpeg takes the frame");
            }
            video.finish().expect("ffmpeg finishes")
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_secs(1));
    targets = bench_render
}
criterion_main!(benches);
