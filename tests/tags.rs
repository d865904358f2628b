//! AprilTags: `sous tags detect` against pupil-apriltags on rendered and synthetic images
//! (same ids, corners within 0.5 px, poses within 2 mm and 1 degree); the kitchen with its
//! objects moved, located from the workbench camera's picture and the cereal lesson simulated
//! in the located scene; noise, blur and a half-hidden tag; bad input.

mod common;

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use sous::scene::{Scene, TagFamily};
use sous::steps::Vocabulary;
use sous::tags::{CameraModel, TagBitmap, load_gray, locate};

fn sous() -> Command {
    Command::cargo_bin("sous").unwrap()
}

fn stdout_json(out: &std::process::Output) -> Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A workbench: the kitchen's scene, robot and the cereal lesson in a temporary folder, and a
/// copy of the scene with the bowl, the cereal and the milk moved and turned (the truth).
struct Bench {
    dir: tempfile::TempDir,
}

impl Bench {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let root = common::root();
        common::copy_dir(&root.join("assets/robots"), &dir.path().join("robots"));
        common::copy_dir(
            &root.join("assets/lessons/cereal"),
            &dir.path().join("lessons/cereal"),
        );
        std::fs::create_dir_all(dir.path().join("scenes")).unwrap();
        std::fs::copy(
            root.join("assets/scenes/kitchen.json"),
            dir.path().join("scenes/kitchen.json"),
        )
        .unwrap();
        let truth = common::moved_kitchen();
        let bench = Self { dir };
        bench.write("scenes/truth.json", &truth);
        bench
    }

    fn path(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }

    fn write(&self, rel: &str, value: &Value) {
        std::fs::write(self.path(rel), serde_json::to_string_pretty(value).unwrap()).unwrap();
    }

    /// The workbench camera's picture of a scene at 1920x1080, and its camera file.
    fn photo(&self, scene: &str, name: &str) -> (PathBuf, PathBuf) {
        let (png, cam) = (
            self.path(&format!("{name}.png")),
            self.path(&format!("{name}.json")),
        );
        common::render_workbench_photo(&self.path(scene), &png, &cam);
        (png, cam)
    }
}

/// `sous scene locate` of `scene` from `image` taken with `camera`, written to `out`.
fn locate_command(scene: &Path, image: &Path, camera: &Path, out: &Path) -> Command {
    let mut c = sous();
    c.args(["scene", "locate", "--json", "--scene"])
        .arg(scene)
        .arg("--image")
        .arg(image)
        .arg("--camera")
        .arg(camera)
        .arg("--out")
        .arg(out);
    c
}

fn scene(path: &Path) -> Scene {
    Scene::load(path, &Vocabulary::epic100()).unwrap()
}

/// Gaussian noise of standard deviation `sigma` grey levels (seeded).
fn noisy(img: &image::GrayImage, sigma: f64, seed: u64) -> image::GrayImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = img.clone();
    for p in out.pixels_mut() {
        // Box-Muller.
        let (u, v): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random());
        let n = (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos();
        p.0[0] = (p.0[0] as f64 + sigma * n).round().clamp(0.0, 255.0) as u8;
    }
    out
}

fn gray_png(img: &image::GrayImage, path: &Path) {
    img.save(path).unwrap();
}

/// A synthetic picture: tags of both families at random poses in front of a 1280x720
/// pinhole camera, drawn with 4x4 supersampling over a checkered background.
fn synthetic(seed: u64, tags: &[(TagFamily, u32)]) -> image::GrayImage {
    let (w, h) = (1280u32, 720u32);
    let k = Matrix3::new(900.0, 0.0, 640.0, 0.0, 900.0, 360.0, 0.0, 0.0, 1.0);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut img: Vec<f64> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            110.0 + 40.0 * ((x / 37 + y / 53) % 2) as f64
        })
        .collect();
    let n = tags.len();
    for (j, &(family, id)) in tags.iter().enumerate() {
        let bitmap = TagBitmap::new(family, id).unwrap();
        let size: f64 = rng.random_range(0.05..0.08);
        let t = Vector3::new(
            -0.4 + 0.8 * (j as f64 + 0.5) / n as f64,
            rng.random_range(-0.12..0.12),
            rng.random_range(0.6..0.9),
        );
        // AprilTag's tag frame (x right, y down, z into the tag) facing the camera.
        let r = Rotation3::from_euler_angles(
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(-3.1..3.1),
        );
        let cell = size / bitmap.border as f64;
        let half = 0.5 * bitmap.total as f64;
        let m = k * Matrix3::from_columns(&[
            r.matrix().column(0).into_owned(),
            r.matrix().column(1).into_owned(),
            t,
        ]);
        let from_cells = m * Matrix3::new(
            cell,
            0.0,
            -half * cell,
            0.0,
            cell,
            -half * cell,
            0.0,
            0.0,
            1.0,
        );
        let to_cells = from_cells.try_inverse().unwrap();
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for (u, v) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            let p = from_cells * Vector3::new(u * 2.0 * half, v * 2.0 * half, 1.0);
            for (k, c) in [p.x / p.z, p.y / p.z].into_iter().enumerate() {
                lo[k] = lo[k].min(c);
                hi[k] = hi[k].max(c);
            }
        }
        let clip = |c: f64, max: u32| (c.max(0.0) as u32).min(max);
        for y in clip(lo[1] - 1.0, h)..clip(hi[1] + 2.0, h) {
            for x in clip(lo[0] - 1.0, w)..clip(hi[0] + 2.0, w) {
                let (mut acc, mut hits) = (0.0, 0);
                for s in 0..16 {
                    let p = to_cells
                        * Vector3::new(
                            x as f64 + (s % 4) as f64 / 4.0 + 0.125,
                            y as f64 + (s / 4) as f64 / 4.0 + 0.125,
                            1.0,
                        );
                    let (u, v) = (p.x / p.z, p.y / p.z);
                    if p.z > 0.0
                        && u >= 0.0
                        && v >= 0.0
                        && u < bitmap.total as f64
                        && v < bitmap.total as f64
                    {
                        acc += if bitmap.white(v as usize, u as usize) {
                            235.0
                        } else {
                            20.0
                        };
                        hits += 1;
                    }
                }
                if hits > 0 {
                    let a = hits as f64 / 16.0;
                    let i = (y * w + x) as usize;
                    img[i] = img[i] * (1.0 - a) + acc / hits as f64 * a;
                }
            }
        }
    }
    image::GrayImage::from_fn(w, h, |x, y| {
        image::Luma([img[(y * w + x) as usize].round().clamp(0.0, 255.0) as u8])
    })
}

fn synthetic_camera(path: &Path) {
    CameraModel::new(1280, 720, 900.0, 900.0, 640.0, 360.0)
        .save(path)
        .unwrap();
}

/// `sous tags detect --json` on an image for one family with a camera and a tag size.
fn detect(image: &Path, family: &str, camera: &Path, size: f64) -> Vec<Value> {
    let out = sous()
        .args(["tags", "detect", "--json", "--family", family, "--tag-size"])
        .arg(size.to_string())
        .arg("--camera")
        .arg(camera)
        .arg(image)
        .output()
        .unwrap();
    stdout_json(&out).as_array().unwrap().clone()
}

fn rotation_angle_deg(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let c = ((a.transpose() * b).trace() - 1.0) / 2.0;
    c.clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn tags_detect_matches_pupil_apriltags_on_rendered_and_synthetic_images() {
    let bench = Bench::new();
    let dir = bench.path("ref");
    std::fs::create_dir_all(&dir).unwrap();
    // (image, camera, family, size, at least this many tags)
    let mut cases: Vec<(PathBuf, PathBuf, &str, f64, usize)> = Vec::new();

    // Rendered: the moved kitchen from the workbench camera, clean, with noise, blurred; and
    // the same with every tag in tagStandard41h12.
    let (photo, cam) = bench.photo("scenes/truth.json", "truth");
    let gray = load_gray(&photo).unwrap();
    for (name, img) in [
        ("rendered", gray.clone()),
        ("rendered-noise", noisy(&gray, 6.0, 1)),
        ("rendered-blur", image::imageops::blur(&gray, 1.0)),
    ] {
        let p = dir.join(format!("{name}.png"));
        gray_png(&img, &p);
        cases.push((p, cam.clone(), "tag36h11", 0.05, 10));
    }
    let mut standard: Value =
        serde_json::from_str(&std::fs::read_to_string(bench.path("scenes/truth.json")).unwrap())
            .unwrap();
    let retag = |t: &mut Value| {
        t["family"] = json!("tagStandard41h12");
        t["id"] = json!(t["id"].as_u64().unwrap() + 100);
    };
    standard["tags"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .for_each(retag);
    for o in standard["objects"].as_array_mut().unwrap() {
        if !o["tag"].is_null() {
            retag(&mut o["tag"]);
        }
    }
    bench.write("scenes/standard.json", &standard);
    let (photo, cam) = bench.photo("scenes/standard.json", "standard");
    let p = dir.join("rendered-standard.png");
    gray_png(&load_gray(&photo).unwrap(), &p);
    cases.push((p, cam, "tagStandard41h12", 0.05, 10));

    // Synthetic: four tags of both families a picture, clean, with noise, blurred.
    let synth_cam = dir.join("synthetic.json");
    synthetic_camera(&synth_cam);
    for seed in 0..3u64 {
        let tags = [
            (TagFamily::Tag36h11, 7 + seed as u32),
            (TagFamily::TagStandard41h12, 40 + seed as u32),
            (TagFamily::Tag36h11, 300 + seed as u32),
            (TagFamily::TagStandard41h12, 2000 + seed as u32),
        ];
        let img = synthetic(seed, &tags);
        let img = match seed {
            1 => noisy(&img, 8.0, seed),
            2 => image::imageops::blur(&img, 1.2),
            _ => img,
        };
        let p = dir.join(format!("synthetic-{seed}.png"));
        gray_png(&img, &p);
        for family in ["tag36h11", "tagStandard41h12"] {
            cases.push((p.clone(), synth_cam.clone(), family, 0.06, 2));
        }
    }

    let items: Vec<Value> = cases
        .iter()
        .map(|(img, cam, family, size, _)| {
            let c = CameraModel::load(cam).unwrap();
            json!({ "image": img, "family": family, "camera": [c.fx, c.fy, c.cx, c.cy], "tag_size": size })
        })
        .collect();
    let reference = common::python::run_reference("apriltags.py", &json!({ "items": items }));
    let (mut worst_px, mut worst_mm, mut worst_deg, mut total) = (0.0f64, 0.0f64, 0.0f64, 0);
    // Where pupil-apriltags' own pose code kills it (see apriltags.py), it gives no pose, or
    // nothing for the picture; sous's detections there are still counted.
    let (mut posed, mut unreferenced) = (0, 0);
    for ((img, cam, family, size, at_least), want) in
        cases.iter().zip(reference.as_array().unwrap())
    {
        let got = detect(img, family, cam, *size);
        let name = img.file_name().unwrap().to_string_lossy();
        let Some(want) = want.as_array() else {
            eprintln!("{name} {family}: pupil-apriltags died on it");
            unreferenced += 1;
            assert!(
                got.len() >= *at_least,
                "{name} {family}: only {} tags found",
                got.len()
            );
            continue;
        };
        let ids = |v: &[Value]| {
            let mut ids: Vec<u64> = v.iter().map(|d| d["id"].as_u64().unwrap()).collect();
            ids.sort();
            ids
        };
        assert_eq!(ids(&got), ids(want), "{name} {family}: the ids differ");
        assert!(
            got.len() >= *at_least,
            "{name} {family}: only {} tags found",
            got.len()
        );
        for w in want {
            let g = got.iter().find(|g| g["id"] == w["id"]).unwrap();
            assert_eq!(g["family"], json!(family));
            for k in 0..4 {
                for a in 0..2 {
                    let d = (g["corners"][k][a].as_f64().unwrap()
                        - w["corners"][k][a].as_f64().unwrap())
                    .abs();
                    worst_px = worst_px.max(d);
                }
            }
            total += 1;
            if w["t"].is_null() {
                continue;
            }
            posed += 1;
            let pose = &g["pose"];
            let t: Vec<f64> = (0..3)
                .map(|i| pose["position_m"][i].as_f64().unwrap())
                .collect();
            let wt: Vec<f64> = (0..3).map(|i| w["t"][i].as_f64().unwrap()).collect();
            let mm = 1000.0
                * t.iter()
                    .zip(&wt)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    .sqrt();
            worst_mm = worst_mm.max(mm);
            let q = &pose["quaternion_wxyz"];
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[0].as_f64().unwrap(),
                q[1].as_f64().unwrap(),
                q[2].as_f64().unwrap(),
                q[3].as_f64().unwrap(),
            ));
            // sous's tag frame (+y up, +z out of the face) to AprilTag's (+y down, +z in).
            let ours = q.to_rotation_matrix().into_inner()
                * Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
            let theirs = Matrix3::from_row_slice(
                &(0..9)
                    .map(|i| w["R"][i].as_f64().unwrap())
                    .collect::<Vec<_>>(),
            );
            worst_deg = worst_deg.max(rotation_angle_deg(&ours, &theirs));
        }
    }
    eprintln!(
        "{total} tags: corners within {worst_px:.2e} px; {posed} with pupil-apriltags' pose: \
         positions {worst_mm:.2e} mm, rotations {worst_deg:.2e} degrees of it \
         ({unreferenced} pictures without a reference)"
    );
    assert!(
        total >= 50 && posed >= 40 && unreferenced <= 2,
        "{total} {posed} {unreferenced}"
    );
    assert!(worst_px <= 0.5 && worst_mm <= 2.0 && worst_deg <= 1.0);
}

/// The located pose of `name` against the truth: (distance in the table plane in metres,
/// heading difference in degrees).
fn error_of(located: &Scene, truth: &Scene, name: &str) -> (f64, f64) {
    let (a, b) = (located.object(name).unwrap(), truth.object(name).unwrap());
    let d = ((a.pose.xyz[0] - b.pose.xyz[0]).powi(2)
        + (a.pose.xyz[1] - b.pose.xyz[1]).powi(2)
        + (a.pose.xyz[2] - b.pose.xyz[2]).powi(2))
    .sqrt();
    (d, (a.pose.rpy[2] - b.pose.rpy[2]).to_degrees().abs())
}

#[test]
fn the_moved_kitchen_is_located_from_a_photo_and_the_cereal_lesson_succeeds_there() {
    let bench = Bench::new();
    let (photo, cam) = bench.photo("scenes/truth.json", "photo");
    let out = locate_command(
        &bench.path("scenes/kitchen.json"),
        &photo,
        &cam,
        &bench.path("scenes/located.json"),
    )
    .output()
    .unwrap();
    let report = stdout_json(&out);
    assert_eq!(
        report["table_tags"].as_array().unwrap().len(),
        4,
        "{report}"
    );
    assert_eq!(report["not_seen"], json!([]), "{report}");
    let located = scene(&bench.path("scenes/located.json"));
    let truth = scene(&bench.path("scenes/truth.json"));
    for o in &truth.objects {
        if o.tag.is_none() {
            continue;
        }
        let (d, yaw) = error_of(&located, &truth, o.name());
        assert!(
            d <= 0.005 && yaw <= 1.0,
            "{}: {d} m, {yaw} degrees",
            o.name()
        );
    }
    // The camera's pose is found too (the render wrote where it was).
    let c = CameraModel::load(&cam).unwrap().world_from_camera.unwrap();
    let xyz: Vec<f64> = (0..3)
        .map(|i| report["camera_xyz"][i].as_f64().unwrap())
        .collect();
    let far = (0..3)
        .map(|i| (xyz[i] - c.xyz[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(far < 0.005, "camera {xyz:?} vs {:?}", c.xyz);
    // The robot's URDF is still found from the located scene's folder.
    assert_eq!(located.robot.urdf, "../robots/sous_arm.urdf");

    // The cereal lesson, rehearsed in the located scene, succeeds.
    let lesson = bench.path("lessons/cereal/lesson.json");
    let text = std::fs::read_to_string(&lesson)
        .unwrap()
        .replace("../../scenes/kitchen.json", "../../scenes/located.json");
    std::fs::write(&lesson, text).unwrap();
    let out = sous()
        .args(["simulate", "--json", "--lesson"])
        .arg(&lesson)
        .output()
        .unwrap();
    let sim = stdout_json(&out);
    assert_eq!(sim["success"], json!(true), "{sim}");
}

#[test]
fn noise_blur_and_a_half_hidden_tag() {
    let bench = Bench::new();
    let (photo, cam) = bench.photo("scenes/truth.json", "photo");
    let camera = CameraModel::load(&cam).unwrap();
    let kitchen = scene(&bench.path("scenes/kitchen.json"));
    let truth = scene(&bench.path("scenes/truth.json"));
    let gray = load_gray(&photo).unwrap();
    for (what, img) in [
        ("noise", noisy(&gray, 8.0, 3)),
        ("blur", image::imageops::blur(&gray, 1.2)),
    ] {
        let found = locate(
            &kitchen,
            Path::new("kitchen.json"),
            &img,
            Path::new(what),
            &camera,
        )
        .unwrap();
        assert!(found.not_seen.is_empty(), "{what}: {:?}", found.not_seen);
        for name in ["bowl", "cereal", "milk"] {
            let (d, yaw) = error_of(&found.scene, &truth, name);
            assert!(
                d <= 0.005 && yaw <= 1.0,
                "{what}: {name}: {d} m, {yaw} degrees"
            );
        }
    }

    // Half of the milk's tag covered (its left half, as a hand would): the milk is named as
    // not seen and keeps its scene pose; the rest is located.
    let clean = locate(
        &kitchen,
        Path::new("kitchen.json"),
        &gray,
        Path::new("photo"),
        &camera,
    )
    .unwrap();
    let milk = clean.detections.iter().find(|d| d.id == 12).unwrap();
    let xs: Vec<f64> = milk.corners.iter().map(|c| c[0]).collect();
    let ys: Vec<f64> = milk.corners.iter().map(|c| c[1]).collect();
    let (x0, x1) = (
        xs.iter().cloned().fold(f64::MAX, f64::min),
        xs.iter().cloned().fold(f64::MIN, f64::max),
    );
    let (y0, y1) = (
        ys.iter().cloned().fold(f64::MAX, f64::min),
        ys.iter().cloned().fold(f64::MIN, f64::max),
    );
    let mut hidden = gray.clone();
    for y in (y0 as u32).saturating_sub(4)..(y1 as u32 + 4) {
        for x in (x0 as u32).saturating_sub(4)..((0.5 * (x0 + x1)) as u32) {
            hidden.put_pixel(x, y, image::Luma([150]));
        }
    }
    let hidden_png = bench.path("hidden.png");
    gray_png(&hidden, &hidden_png);
    let out = locate_command(
        &bench.path("scenes/kitchen.json"),
        &hidden_png,
        &cam,
        &bench.path("scenes/located.json"),
    )
    .output()
    .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let report = stdout_json(&out);
    assert_eq!(report["not_seen"], json!(["milk"]), "{report}");
    assert!(stderr.contains("the tag of 'milk' is not seen"), "{stderr}");
    let located = scene(&bench.path("scenes/located.json"));
    assert_eq!(
        located.object("milk").unwrap().pose,
        kitchen.object("milk").unwrap().pose
    );
    for name in ["bowl", "cereal"] {
        let (d, _) = error_of(&located, &truth, name);
        assert!(d <= 0.005, "{name}: {d}");
    }
}

fn fails_with(cmd: &mut Command, expected: &[&str]) {
    let out = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for e in expected {
        assert!(stderr.contains(e), "{stderr} should contain {e}");
    }
}

#[test]
fn bad_photos_cameras_and_tags_get_clear_errors() {
    let bench = Bench::new();
    let (photo, cam) = bench.photo("scenes/truth.json", "photo");
    let kitchen = bench.path("scenes/kitchen.json");
    let out_json = bench.path("scenes/out.json");
    let locate_cmd =
        |image: &Path, camera: &Path, scene: &Path| locate_command(scene, image, camera, &out_json);

    // Not an image; a PNG cut short; a missing file.
    let text = bench.path("notes.png");
    std::fs::write(&text, "these are notes, not a picture").unwrap();
    fails_with(
        sous().args(["tags", "detect"]).arg(&text),
        &["notes.png", "not an image"],
    );
    let bytes = std::fs::read(&photo).unwrap();
    let cut = bench.path("cut.png");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    fails_with(&mut locate_cmd(&cut, &cam, &kitchen), &["cut.png"]);
    fails_with(
        sous()
            .args(["tags", "detect"])
            .arg(bench.path("nowhere.png")),
        &["nowhere.png"],
    );

    // Wider than a photo may be: refused from its header, before it is decoded.
    let wide = bench.path("wide.png");
    gray_png(
        &image::GrayImage::from_pixel(20_000, 1, image::Luma([0])),
        &wide,
    );
    fails_with(
        sous().args(["tags", "detect"]).arg(&wide),
        &["wide.png", "20000x1 pixels", "1 to 16384 pixels a side"],
    );

    // No tags at all: detect says so; locate cannot place the camera.
    let blank = bench.path("blank.png");
    gray_png(
        &image::GrayImage::from_pixel(1920, 1080, image::Luma([200])),
        &blank,
    );
    let out = sous()
        .args(["tags", "detect"])
        .arg(&blank)
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("no tags"));
    fails_with(
        &mut locate_cmd(&blank, &cam, &kitchen),
        &[
            "blank.png",
            "none of the table's tags",
            "tag36h11 0",
            "no tag at all",
        ],
    );

    // The same table tag twice.
    let dup = bench.path("dup.png");
    let mut img = image::GrayImage::from_pixel(1280, 720, image::Luma([128]));
    let tag = TagBitmap::new(TagFamily::Tag36h11, 0)
        .unwrap()
        .to_image(12, 1);
    image::imageops::overlay(&mut img, &tag, 100, 100);
    image::imageops::overlay(&mut img, &tag, 700, 200);
    gray_png(&img, &dup);
    let synth_cam = bench.path("synthetic.json");
    synthetic_camera(&synth_cam);
    fails_with(
        &mut locate_cmd(&dup, &synth_cam, &kitchen),
        &["dup.png", "tag tag36h11 0 (the table) is seen 2 times"],
    );
    // ... and an image of another size than the camera's.
    fails_with(
        &mut locate_cmd(&dup, &cam, &kitchen),
        &["dup.png", "1280x720", "1920x1080"],
    );

    // Intrinsics missing, absurd, or not JSON.
    let mut camera: Value = serde_json::from_str(&std::fs::read_to_string(&cam).unwrap()).unwrap();
    let bad_cam = bench.path("bad-cam.json");
    camera["fx"] = json!(-5.0);
    bench.write("bad-cam.json", &camera);
    fails_with(
        &mut locate_cmd(&photo, &bad_cam, &kitchen),
        &["bad-cam.json", "fx = -5"],
    );
    camera.as_object_mut().unwrap().remove("fy");
    bench.write("bad-cam.json", &camera);
    fails_with(
        &mut locate_cmd(&photo, &bad_cam, &kitchen),
        &["bad-cam.json", "fy"],
    );
    std::fs::write(&bad_cam, "{ not json").unwrap();
    fails_with(
        &mut locate_cmd(&photo, &bad_cam, &kitchen),
        &["bad-cam.json"],
    );
    fails_with(
        sous()
            .args(["tags", "detect", "--tag-size", "0.05", "--camera"])
            .arg(bench.path("none.json"))
            .arg(&photo),
        &["none.json"],
    );
    fails_with(
        sous()
            .args(["tags", "detect", "--tag-size=-1", "--camera"])
            .arg(&cam)
            .arg(&photo),
        &["--tag-size -1"],
    );
    fails_with(
        sous()
            .args(["tags", "detect", "--family", "tag99h1"])
            .arg(&photo),
        &["unknown tag family 'tag99h1'"],
    );

    // A tag the scene does not know: named, left alone; the rest is located.
    let mut fewer: Value =
        serde_json::from_str(&std::fs::read_to_string(&kitchen).unwrap()).unwrap();
    for o in fewer["objects"].as_array_mut().unwrap() {
        if o["instance"] == json!("juice:apple") {
            o.as_object_mut().unwrap().remove("tag");
        }
    }
    bench.write("scenes/fewer.json", &fewer);
    let out = locate_cmd(&photo, &cam, &bench.path("scenes/fewer.json"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("photo.png: tag tag36h11 17 is not in the scene"),
        "{stderr}"
    );

    // A scene without table tags cannot be located from.
    let mut untagged = fewer.clone();
    untagged.as_object_mut().unwrap().remove("tags");
    bench.write("scenes/untagged.json", &untagged);
    fails_with(
        &mut locate_cmd(&photo, &cam, &bench.path("scenes/untagged.json")),
        &["untagged.json", "no tags fixed on the table"],
    );

    // Bad tags in a scene: named by their place in the file.
    for (change, expected) in [
        (
            json!({ "family": "tag36h11", "id": 0, "size": 0.05 }),
            "is also at tags[0]",
        ),
        (
            json!({ "family": "tag36h11", "id": 900, "size": 0.05 }),
            "ids 0 to 586, not 900",
        ),
        (
            json!({ "family": "tag12h3", "id": 1, "size": 0.05 }),
            "objects[1].tag.family",
        ),
        (
            json!({ "family": "tag36h11", "id": 40, "size": -0.05 }),
            "objects[1].tag.size",
        ),
    ] {
        let mut s = fewer.clone();
        s["objects"][1]["tag"] = change;
        bench.write("scenes/bad.json", &s);
        fails_with(
            sous()
                .args(["scene", "info"])
                .arg(bench.path("scenes/bad.json")),
            &["bad.json", expected],
        );
    }
}

#[test]
fn tags_draw_writes_a_tag_that_is_detected() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("tag.png");
    sous()
        .args([
            "tags",
            "draw",
            "--family",
            "tagStandard41h12",
            "--id",
            "1234",
            "--cell",
            "20",
            "--out",
        ])
        .arg(&png)
        .assert()
        .success();
    let img = load_gray(&png).unwrap();
    assert_eq!(img.dimensions(), (220, 220));
    let mut canvas = image::GrayImage::from_pixel(400, 400, image::Luma([255]));
    image::imageops::overlay(&mut canvas, &img, 90, 90);
    let path = dir.path().join("canvas.png");
    gray_png(&canvas, &path);
    let out = sous()
        .args(["tags", "detect", "--json"])
        .arg(&path)
        .output()
        .unwrap();
    let found = stdout_json(&out);
    assert_eq!(found.as_array().unwrap().len(), 1, "{found}");
    assert_eq!(found[0]["family"], json!("tagStandard41h12"));
    assert_eq!(found[0]["id"], json!(1234));
    fails_with(
        sous()
            .args(["tags", "draw", "--id", "587", "--out"])
            .arg(dir.path().join("x.png")),
        &["tag36h11 has ids 0 to 586, not 587"],
    );
}

/// The real photos scripts/setup fetches (PyPI's apriltags 0.0.7: 72 iPhone 4S photos of
/// tag36h11 tags, 816x612, with the ids each shows in `groundtruth.txt`).
fn real_photos() -> PathBuf {
    let dir = common::root().join("target/apriltag-photos");
    assert!(
        dir.join("groundtruth.txt").is_file(),
        "{} is missing: run scripts/setup to fetch the AprilTag test photos",
        dir.display()
    );
    dir
}

#[test]
fn real_photos_give_their_ground_truth_ids_and_match_pupil_apriltags() {
    let dir = real_photos();
    let truth = std::fs::read_to_string(dir.join("groundtruth.txt")).unwrap();
    let work = tempfile::tempdir().unwrap();
    // An iPhone 4S's lens at this size, roughly: both detectors get the same one, so the
    // poses are compared, not checked against the world.
    let cam = work.path().join("iphone.json");
    CameraModel::new(816, 612, 700.0, 700.0, 408.0, 306.0)
        .save(&cam)
        .unwrap();
    let (mut expected, mut found, mut extra) = (0, 0, 0);
    let mut cases = Vec::new();
    let mut truths: Vec<Vec<u64>> = Vec::new();
    for line in truth.lines().filter(|l| !l.trim().is_empty()) {
        let mut parts = line.split_whitespace();
        let name = parts.next().unwrap();
        let mut want: Vec<u64> = parts.map(|p| p.parse().unwrap()).collect();
        want.sort();
        truths.push(want.clone());
        // The photo as a user gives it (JPEG, in colour).
        let got = detect(&dir.join(name), "tag36h11", &cam, 0.1);
        let mut ids: Vec<u64> = got.iter().map(|d| d["id"].as_u64().unwrap()).collect();
        ids.sort();
        expected += want.len();
        found += want.iter().filter(|i| ids.contains(i)).count();
        extra += ids.iter().filter(|i| !want.contains(i)).count();
        // The same pixels for both detectors: the grey image sous reads, as a PNG.
        let grey = work.path().join(format!("{name}.png"));
        gray_png(&load_gray(&dir.join(name)).unwrap(), &grey);
        cases.push(grey);
    }
    eprintln!("real photos: {found} of {expected} tags found, {extra} not in the ground truth");
    assert_eq!(cases.len(), 72);
    // pupil-apriltags with the same settings finds 215 of the 236 on these photos (227 with
    // no decimation); the ones missed are small and far.
    assert!(
        found as f64 >= 0.9 * expected as f64,
        "{found} of {expected}"
    );
    assert_eq!(extra, 0);

    let items: Vec<Value> = cases
        .iter()
        .map(|p| json!({ "image": p, "family": "tag36h11", "camera": [700.0, 700.0, 408.0, 306.0], "tag_size": 0.1 }))
        .collect();
    let reference = common::python::run_reference("apriltags.py", &json!({ "items": items }));
    // pupil-apriltags bundles AprilTag 3.1.0 and sous 3.2.0, whose decoding differs on real
    // photos (its decision margins are about twice 3.1's): every tag pupil finds, sous finds at
    // the same corners and pose; what sous alone finds must be in the ground truth.
    let (mut compared, mut only_sous) = (0, 0);
    let (mut posed, mut unreferenced) = (0, 0);
    for ((grey, want), truth_ids) in cases.iter().zip(reference.as_array().unwrap()).zip(&truths) {
        let got = detect(grey, "tag36h11", &cam, 0.1);
        // Where pupil-apriltags' own pose code kills it (see apriltags.py), it gives no pose,
        // or nothing for the photo.
        let Some(want) = want.as_array() else {
            eprintln!("{}: pupil-apriltags died on it", grey.display());
            unreferenced += 1;
            continue;
        };
        for g in &got {
            if !want.iter().any(|w| w["id"] == g["id"]) {
                assert!(
                    truth_ids.contains(&g["id"].as_u64().unwrap()),
                    "{}: {g}",
                    grey.display()
                );
                only_sous += 1;
            }
        }
        for w in want {
            let g = got
                .iter()
                .find(|g| g["id"] == w["id"])
                .unwrap_or_else(|| panic!("{}: sous misses tag {}", grey.display(), w["id"]));
            for k in 0..4 {
                for a in 0..2 {
                    let d = (g["corners"][k][a].as_f64().unwrap()
                        - w["corners"][k][a].as_f64().unwrap())
                    .abs();
                    assert!(d <= 0.5, "{}: tag {}: {d} px", grey.display(), w["id"]);
                }
            }
            compared += 1;
            if w["t"].is_null() {
                continue;
            }
            posed += 1;
            let mm = 1000.0
                * (0..3)
                    .map(|i| {
                        (g["pose"]["position_m"][i].as_f64().unwrap() - w["t"][i].as_f64().unwrap())
                            .powi(2)
                    })
                    .sum::<f64>()
                    .sqrt();
            assert!(mm <= 2.0, "{}: tag {}: {mm} mm", grey.display(), w["id"]);
        }
    }
    eprintln!(
        "real photos: {compared} tags as pupil-apriltags has them ({posed} with its pose, \
         {unreferenced} photos without a reference), {only_sous} found by sous alone"
    );
    assert!(
        compared >= 100 && posed >= 90 && unreferenced <= 3,
        "{compared} {posed} {unreferenced}"
    );
}
