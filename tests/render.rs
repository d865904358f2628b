//! The renderer on the bundled kitchen: golden screenshots per camera preset, projection of
//! links into the image, particles, missing meshes, bad input, and MP4 output.
//!
//! Goldens live in `screenshots/`; `UPDATE_SNAPSHOTS=1 cargo test --test render` rewrites
//! them. They are rendered by Mesa's lavapipe (software Vulkan), so that any machine without
//! a GPU reproduces them.

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard, OnceLock};

use image::RgbaImage;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use sous::motion::robot::{Robot, TriangleMesh};
use sous::render::{
    Camera, CameraPreset, DrawItem, FrameDesc, ItemShape, RenderError, Renderer, RobotVisuals,
    VideoError, VideoWriter, frame_for, initial_state, visual_centre,
};
use sous::scene::Scene;
use sous::sim::{ParticleGroup, WorldState};
use sous::steps::Vocabulary;

const W: u32 = 320;
const H: u32 = 240;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

struct Kitchen {
    scene: Scene,
    robot: Robot,
    visuals: RobotVisuals,
    home: WorldState,
}

fn kitchen() -> &'static Kitchen {
    static K: OnceLock<Kitchen> = OnceLock::new();
    K.get_or_init(|| {
        let path = root().join("assets/scenes/kitchen.json");
        let scene = Scene::load(&path, &Vocabulary::epic100()).unwrap();
        let robot = Robot::load(&scene.robot_urdf(&path).unwrap(), &[]).unwrap();
        let visuals = RobotVisuals::new(&robot);
        let home = initial_state(&scene, &robot).unwrap();
        Kitchen {
            scene,
            robot,
            visuals,
            home,
        }
    })
}

/// One renderer for the whole test binary: lavapipe devices are slow to make, and renders
/// serialise on the CPU anyway.
fn renderer() -> MutexGuard<'static, Renderer> {
    static R: OnceLock<Mutex<Renderer>> = OnceLock::new();
    R.get_or_init(|| {
        let r = Renderer::new_headless().unwrap_or_else(|e| panic!("{e}"));
        eprintln!("adapter: {}", r.adapter_info());
        Mutex::new(r)
    })
    .lock()
    .unwrap_or_else(|p| p.into_inner())
}

fn home_frame(camera: Camera) -> FrameDesc {
    let k = kitchen();
    let (frame, warnings) = frame_for(&k.scene, &k.robot, &k.visuals, &k.home, camera);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert!(
        k.visuals.warnings().is_empty(),
        "{:?}",
        k.visuals.warnings()
    );
    frame
}

/// Compares with `screenshots/<name>.png`: at most 0.5% of pixels may differ by more than 24
/// in a channel, and the mean absolute difference must stay under 1 count.
fn check_golden(name: &str, img: &RgbaImage) {
    let dir = root().join("screenshots");
    let golden = dir.join(format!("{name}.png"));
    let new = dir.join(format!("{name}.new.png"));
    if std::env::var("UPDATE_SNAPSHOTS").is_ok_and(|v| v == "1") {
        std::fs::create_dir_all(&dir).unwrap();
        img.save(&golden).unwrap();
        let _ = std::fs::remove_file(&new);
        return;
    }
    let Ok(expected) = image::open(&golden) else {
        img.save(&new).unwrap();
        panic!(
            "no golden {}; wrote {} (accept it with UPDATE_SNAPSHOTS=1)",
            golden.display(),
            new.display()
        );
    };
    let expected = expected.to_rgba8();
    assert_eq!(expected.dimensions(), img.dimensions(), "{name}: size");
    let (mut big, mut sum) = (0usize, 0u64);
    for (a, b) in expected.pixels().zip(img.pixels()) {
        let d: Vec<u32> = (0..4).map(|c| a[c].abs_diff(b[c]) as u32).collect();
        sum += d.iter().map(|&x| x as u64).sum::<u64>();
        big += usize::from(d.iter().any(|&x| x > 24));
    }
    let n = (img.width() * img.height()) as usize;
    let mean = sum as f64 / (4 * n) as f64;
    if big as f64 > 0.005 * n as f64 || mean >= 1.0 {
        img.save(&new).unwrap();
        panic!(
            "{name}: {big} of {n} pixels differ by more than 24, mean difference {mean:.3}; \
             wrote {}",
            new.display()
        );
    }
    let _ = std::fs::remove_file(&new);
}

fn screenshot(preset: CameraPreset) {
    let camera = preset.camera(&kitchen().scene);
    let img = renderer()
        .render_rgba(&home_frame(camera), W, H)
        .unwrap_or_else(|e| panic!("{e}"));
    check_golden(&format!("kitchen_{}", preset.name()), &img);
}

#[test]
fn screenshot_front() {
    screenshot(CameraPreset::Front);
}

#[test]
fn screenshot_side() {
    screenshot(CameraPreset::Side);
}

#[test]
fn screenshot_top() {
    screenshot(CameraPreset::Top);
}

#[test]
fn screenshot_head() {
    screenshot(CameraPreset::Head);
}

#[test]
fn screenshot_workbench() {
    screenshot(CameraPreset::Workbench);
}

/// The workbench camera's pinhole model (what `render --camera-out` writes) puts world points
/// where the renderer's projection does, and the tags of the kitchen where they are drawn.
#[test]
fn the_workbench_camera_model_projects_as_the_renderer_does() {
    let k = kitchen();
    let camera = CameraPreset::Workbench.camera(&k.scene);
    let (w, h) = (1920, 1080);
    let model = camera.model(w, h);
    let camera_from_world = camera.world_from_camera().inverse();
    let pose = model.world_from_camera.unwrap();
    let stored = sous::geometry::pose_from_xyz_rpy(pose.xyz, pose.rpy);
    assert!(
        (stored.translation.vector - camera.world_from_camera().translation.vector).norm() < 1e-9
    );
    for p in [
        [0.5, 0.0, 0.0],
        [0.2, -0.6, 0.0],
        [0.8, 0.6, 0.0],
        [0.36, -0.3, 0.06],
        [0.7, 0.2, 0.2],
    ] {
        let renderer = camera.project(p, w, h).unwrap();
        let pinhole = model
            .project(camera_from_world * nalgebra::Point3::from(p))
            .unwrap();
        let stored_px = model
            .project(stored.inverse() * nalgebra::Point3::from(p))
            .unwrap();
        for i in 0..2 {
            assert!(
                (renderer[i] as f64 - pinhole[i]).abs() < 1e-2,
                "{p:?}: {renderer:?} vs {pinhole:?}"
            );
            assert!((stored_px[i] - pinhole[i]).abs() < 1e-6);
        }
    }
}

fn differs(a: &image::Rgba<u8>, b: &image::Rgba<u8>) -> bool {
    (0..3).any(|c| a[c].abs_diff(b[c]) > 12)
}

#[test]
fn links_appear_where_the_camera_projects_them() {
    let k = kitchen();
    for preset in [CameraPreset::Front, CameraPreset::Side] {
        let camera = preset.camera(&k.scene);
        let with = home_frame(camera);
        let mut without = with.clone();
        without.items.retain(|i| !i.label.starts_with("link "));
        let (a, b) = {
            let mut r = renderer();
            (
                r.render_rgba(&with, W, H).unwrap(),
                r.render_rgba(&without, W, H).unwrap(),
            )
        };
        for link in ["link4", "hand"] {
            let p = visual_centre(&k.scene, &k.robot, &k.home.q, link).unwrap();
            let [x, y] = camera
                .project(p, W, H)
                .unwrap_or_else(|| panic!("{link} is outside the {preset:?} view"));
            let (x, y) = (x as i64, y as i64);
            let mut hits = 0;
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (px, py) = ((x + dx) as u32, (y + dy) as u32);
                    hits += usize::from(differs(a.get_pixel(px, py), b.get_pixel(px, py)));
                }
            }
            assert!(
                differs(
                    a.get_pixel(x as u32, y as u32),
                    b.get_pixel(x as u32, y as u32)
                ) && hits >= 7,
                "{link} in the {preset:?} view: pixel ({x}, {y}) looks like the scene without \
                 the robot ({hits} of 9 differ)"
            );
        }
    }
}

#[test]
fn particles_show_in_their_colour() {
    let k = kitchen();
    let mut state = k.home.clone();
    // A block of juice above the middle of the table.
    let positions = (0..216)
        .map(|i| {
            let (a, b, c) = (i % 6, (i / 6) % 6, i / 36);
            [
                0.45 + 0.02 * a as f32,
                -0.05 + 0.02 * b as f32,
                0.25 + 0.02 * c as f32,
            ]
        })
        .collect();
    state.particles.push(ParticleGroup {
        source: "juice:orange".into(),
        class: "juice".into(),
        radius_m: 0.01,
        positions,
    });
    let camera = CameraPreset::Front.camera(&k.scene);
    let (frame, warnings) = frame_for(&k.scene, &k.robot, &k.visuals, &state, camera);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(frame.particles.len(), 216);
    let img = renderer().render_rgba(&frame, W, H).unwrap();
    let plain = renderer().render_rgba(&home_frame(camera), W, H).unwrap();
    let orange = img
        .pixels()
        .zip(plain.pixels())
        .filter(|(a, b)| differs(a, b) && a[0] > 120 && a[0] as i32 - a[2] as i32 > 80)
        .count();
    assert!(orange > 100, "only {orange} juice-coloured pixels");
}

const MISSING_MESH_URDF: &str = r#"<robot name="r">
  <link name="base"><visual><geometry><box size="0.2 0.2 0.1"/></geometry></visual></link>
  <link name="tool"><visual><geometry><mesh filename="package://nowhere/meshes/tool.stl"/></geometry></visual></link>
  <joint name="j" type="revolute"><origin xyz="0 0 0.3"/><parent link="base"/><child link="tool"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"#;

#[test]
fn a_missing_mesh_is_a_placeholder_and_one_warning() {
    let dir = tempfile::tempdir().unwrap();
    let robot = Robot::from_urdf_str(
        MISSING_MESH_URDF,
        &dir.path().join("r.urdf"),
        dir.path(),
        &[],
    )
    .unwrap();
    let visuals = RobotVisuals::new(&robot);
    assert_eq!(visuals.warnings().len(), 1, "{:?}", visuals.warnings());
    let w = &visuals.warnings()[0];
    assert!(w.contains("'tool'") && w.contains("tool.stl"), "{w}");
    let k = kitchen();
    let mut state = k.home.clone();
    state.q = vec![0.0];
    let camera = Camera::parse("0,30,1.5", &k.scene).unwrap();
    for _ in 0..2 {
        let (frame, warnings) = frame_for(&k.scene, &robot, &visuals, &state, camera);
        assert!(
            warnings.is_empty(),
            "mesh warnings are not repeated: {warnings:?}"
        );
        let tool = frame.items.iter().find(|i| i.label == "link tool").unwrap();
        assert_eq!(tool.shape, ItemShape::Box { size: [0.05; 3] });
        assert!((tool.world_from_local.translation.vector.z - 0.3).abs() < 1e-12);
        renderer().render_rgba(&frame, 64, 48).unwrap();
    }
}

#[test]
fn bad_sizes_and_poses_are_errors() {
    let camera = CameraPreset::Front.camera(&kitchen().scene);
    let frame = home_frame(camera);
    let mut r = renderer();
    for (w, h) in [(0, 240), (320, 0), (9000, 100)] {
        match r.render_rgba(&frame, w, h) {
            Err(RenderError::InvalidSize { width, height }) => assert_eq!((width, height), (w, h)),
            other => panic!("{w}x{h}: {:?}", other.map(|_| ())),
        }
    }
    let mut bad = frame.clone();
    bad.items.push(DrawItem {
        label: "object ghost".into(),
        shape: ItemShape::Sphere { radius: 0.1 },
        world_from_local: Isometry3::from_parts(
            Translation3::new(f64::NAN, 0.0, 0.0),
            UnitQuaternion::identity(),
        ),
        rgba: [1.0; 4],
    });
    let err = r.render_rgba(&bad, 32, 32).unwrap_err().to_string();
    assert!(err.contains("object ghost"), "{err}");
    let mut bad = frame.clone();
    bad.items.push(DrawItem {
        label: "link broken".into(),
        shape: ItemShape::Mesh(std::sync::Arc::new(TriangleMesh {
            vertices: vec![[0.0; 3]; 3],
            normals: Vec::new(),
            triangles: vec![[0, 1, 7]],
        })),
        world_from_local: Isometry3::identity(),
        rgba: [1.0; 4],
    });
    let err = r.render_rgba(&bad, 32, 32).unwrap_err().to_string();
    assert!(
        err.contains("link broken") && err.contains("vertex"),
        "{err}"
    );
    // The renderer still works after refusing a frame.
    r.render_rgba(&frame, 32, 32).unwrap();
}

#[test]
fn bad_camera_text_names_the_text_and_the_forms() {
    let scene = &kitchen().scene;
    for text in ["sideways", "10,abc,2", "10,20", "10,95,2", "10,20,-1"] {
        let err = Camera::parse(text, scene).unwrap_err().to_string();
        assert!(
            err.contains(&format!("'{text}'"))
                && err.contains("front")
                && err.contains("YAW,PITCH,DIST"),
            "{err}"
        );
    }
    let c = Camera::parse(" 30, 25 ,2.5", scene).unwrap();
    assert_eq!((c.yaw_deg, c.pitch_deg, c.distance_m), (30.0, 25.0, 2.5));
    assert_eq!(
        Camera::parse("TOP", scene).unwrap(),
        CameraPreset::Top.camera(scene)
    );
    assert!("diagonal".parse::<CameraPreset>().is_err());
}

fn ffmpeg_present() -> bool {
    std::process::Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok()
}

#[test]
fn videos_are_valid_mp4_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("clip.mp4");
    if !ffmpeg_present() {
        let err = VideoWriter::create(&out, 64, 48, 10.0).err();
        assert!(matches!(err, Some(VideoError::FfmpegMissing)), "{err:?}");
        return;
    }
    let k = kitchen();
    let mut video = VideoWriter::create(&out, 64, 48, 10.0).unwrap();
    for i in 0..5 {
        let mut camera = CameraPreset::Front.camera(&k.scene);
        camera.yaw_deg += 5.0 * i as f64;
        let img = renderer().render_rgba(&home_frame(camera), 64, 48).unwrap();
        video.write_frame(&img).unwrap();
    }
    let wrong = RgbaImage::new(32, 32);
    assert!(matches!(
        video.write_frame(&wrong),
        Err(VideoError::FrameSize { .. })
    ));
    assert!(!out.exists(), "the video appears only when finished");
    assert_eq!(video.finish().unwrap(), out);
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[4..8], b"ftyp", "not an MP4");
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "temporary files left: {names:?}");
    // A new file's usual mode (what the umask lets a plain new file have), not 0600.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let plain = dir.path().join("plain");
        std::fs::write(&plain, b"").unwrap();
        let mode = |p: &std::path::Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&out), mode(&plain));
        std::fs::remove_file(&plain).unwrap();
    }
    if let Ok(probe) = std::process::Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-count_frames"])
        .args([
            "-show_entries",
            "stream=width,height,nb_read_frames",
            "-of",
            "csv=p=0",
        ])
        .arg(&out)
        .output()
    {
        let text = String::from_utf8_lossy(&probe.stdout);
        assert_eq!(text.trim(), "64,48,5", "ffprobe: {text}");
    }
}

#[test]
fn odd_video_sizes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    for (w, h) in [(63, 48), (64, 47), (0, 48)] {
        let err = VideoWriter::create(&dir.path().join("odd.mp4"), w, h, 30.0).err();
        assert!(
            matches!(err, Some(VideoError::OddSize { .. })),
            "{w}x{h}: {err:?}"
        );
    }
    assert!(matches!(
        VideoWriter::create(&dir.path().join("x.mp4"), 64, 48, 0.0).err(),
        Some(VideoError::BadFps(_))
    ));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn meshes_are_uploaded_once() {
    let camera = CameraPreset::Side.camera(&kitchen().scene);
    let frame = home_frame(camera);
    let mut r = renderer();
    r.render_rgba(&frame, 32, 32).unwrap();
    let n = r.cached_meshes();
    r.render_rgba(&frame, 32, 32).unwrap();
    assert_eq!(r.cached_meshes(), n);
}

/// Particles a few pixels wide are drawn with the coarse sphere, larger ones with the fine
/// one: each is a mesh of its own, uploaded when first needed.
#[test]
fn particles_get_the_sphere_their_size_on_screen_needs() {
    let k = kitchen();
    let camera = CameraPreset::Front.camera(&k.scene);
    let with_particle = |radius_m: f32| {
        let mut state = k.home.clone();
        state.particles.push(ParticleGroup {
            source: "juice:orange".into(),
            class: "juice".into(),
            radius_m: radius_m.into(),
            positions: vec![[0.5, 0.0, 0.3]],
        });
        frame_for(&k.scene, &k.robot, &k.visuals, &state, camera).0
    };
    let mut r = renderer();
    r.render_rgba(&home_frame(camera), 320, 180).unwrap();
    let plain = r.cached_meshes();
    // 5 mm at this distance is about a pixel at 320x180: the coarse sphere.
    r.render_rgba(&with_particle(0.005), 320, 180).unwrap();
    assert_eq!(r.cached_meshes(), plain + 1);
    r.render_rgba(&with_particle(0.005), 320, 180).unwrap();
    assert_eq!(r.cached_meshes(), plain + 1, "the coarse sphere is reused");
    // 10 cm covers many pixels: the fine sphere too.
    r.render_rgba(&with_particle(0.1), 320, 180).unwrap();
    assert_eq!(r.cached_meshes(), plain + 2);
}

/// What an embedding UI does: its own device, its own pass, `prepare` then `paint`.
#[test]
fn paints_into_a_callers_render_pass() {
    let instance = wgpu::Instance::new({
        let mut d = wgpu::InstanceDescriptor::new_without_display_handle();
        d.backends = wgpu::Backends::VULKAN;
        d
    });
    let Ok(adapter) = pollster::block_on(instance.request_adapter(&Default::default())) else {
        // The headless tests above already report a missing adapter.
        return;
    };
    let (device, queue) = pollster::block_on(adapter.request_device(&Default::default())).unwrap();
    // A non-sRGB target, as UI swapchains often are: the shader encodes sRGB itself.
    let format = wgpu::TextureFormat::Rgba8Unorm;
    let mut r = Renderer::new(device.clone(), queue.clone(), format).unwrap();
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let texture = |format, usage| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: None,
            size: wgpu::Extent3d {
                width: 64,
                height: 48,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    let colour =
        texture(format, wgpu::TextureUsages::RENDER_ATTACHMENT).create_view(&Default::default());
    let depth = texture(
        sous::render::DEPTH_FORMAT,
        wgpu::TextureUsages::RENDER_ATTACHMENT,
    )
    .create_view(&Default::default());
    let frame = home_frame(CameraPreset::Front.camera(&kitchen().scene));
    let mut encoder = device.create_command_encoder(&Default::default());
    r.prepare(&mut encoder, &frame, 64, 48).unwrap();
    {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: None,
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &colour,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(r.clear_color(&frame)),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        r.paint(&mut pass);
    }
    queue.submit([encoder.finish()]);
    assert!(pollster::block_on(scope.pop()).is_none());
    // The same renderer also reads back Rgba8Unorm frames; they match the sRGB-target ones.
    let own = r.render_rgba(&frame, 64, 48).unwrap();
    let headless = renderer().render_rgba(&frame, 64, 48).unwrap();
    // Edges differ (4x MSAA against none); elsewhere the in-shader sRGB encoding must
    // match the sRGB target's.
    let close = own
        .pixels()
        .zip(headless.pixels())
        .filter(|(a, b)| (0..3).all(|c| a[c].abs_diff(b[c]) <= 3))
        .count();
    let n = 64 * 48;
    assert!(10 * close > 8 * n, "only {close} of {n} pixels agree");
}
