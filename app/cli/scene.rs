use std::path::PathBuf;

use clap::Subcommand;
use serde::Serialize;

use super::print_json;
use super::vocab::VocabArgs;
use crate::scene::Scene;

#[derive(Debug, Subcommand)]
pub enum SceneCommand {
    /// Check a scene (objects against the vocabulary, regions, tasks and goals) and list it.
    #[command(after_help = "Example:\n  sous scene info assets/scenes/kitchen.json --json")]
    Info {
        /// The scene file (sous.scene/1), or `sous:kitchen` for the bundled kitchen.
        #[arg(value_parser = super::scene_arg)]
        scene: PathBuf,
        #[command(flatten)]
        vocab: VocabArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Move a scene's tagged objects to where a photo of the workbench shows them: the
    /// camera's pose from the tags fixed on the table, each object from its own tag.
    #[command(after_help = "Example:\n  \
sous render --scene kitchen.json --camera workbench --size 1920x1080 --out photo.png --camera-out cam.json\n  \
sous scene locate --scene kitchen.json --image photo.png --camera cam.json --out located.json\n\n\
Objects keep their height, roll and pitch (they stand on the table as the scene says) and take\n\
their place and heading from their tag. An object whose tag is not seen keeps its place and is\n\
named on stderr; it is never guessed.")]
    Locate {
        /// The scene (sous.scene/1) with tags on the table and on the objects, or
        /// `sous:kitchen` for the bundled kitchen.
        #[arg(long, value_parser = super::scene_arg)]
        scene: PathBuf,
        /// The photo of the workbench (PNG or JPEG).
        #[arg(long)]
        image: PathBuf,
        /// The camera's intrinsics (sous.camera/1).
        #[arg(long, value_name = "CAM.json")]
        camera: PathBuf,
        /// The scene to write, with the objects moved.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        vocab: VocabArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Serialize)]
struct LocatedOut {
    name: String,
    tag: String,
    from: [f64; 3],
    to: [f64; 3],
    yaw_deg: f64,
    moved_m: f64,
    reprojection_px: f64,
}

#[derive(Serialize)]
struct LocateOut {
    out: PathBuf,
    camera_xyz: [f64; 3],
    camera_rpy: [f64; 3],
    camera_reprojection_px: f64,
    table_tags: Vec<String>,
    located: Vec<LocatedOut>,
    not_seen: Vec<String>,
    warnings: Vec<String>,
}

#[derive(Serialize)]
struct ObjectOut {
    name: String,
    class: String,
    xyz: [f64; 3],
    graspable: bool,
    container: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    contents: Option<String>,
}

#[derive(Serialize)]
struct TaskOut {
    name: String,
    steps: String,
    goals: usize,
}

#[derive(Serialize)]
struct SceneOut {
    warnings: Vec<String>,
    name: String,
    robot: String,
    regions: Vec<String>,
    objects: Vec<ObjectOut>,
    tasks: Vec<TaskOut>,
}

pub fn run(cmd: SceneCommand) -> anyhow::Result<()> {
    match cmd {
        SceneCommand::Locate {
            scene,
            image,
            camera,
            out,
            vocab,
            json,
        } => {
            let vocab = vocab.load()?;
            let s = Scene::load(&scene, &vocab)?;
            let cam = crate::tags::CameraModel::load(&camera)?;
            let gray = crate::tags::load_gray(&image)?;
            let found = crate::tags::locate(&s, &scene, &gray, &image, &cam)?;
            for w in &found.warnings {
                eprintln!("warning: {w}");
            }
            for name in &found.not_seen {
                eprintln!(
                    "warning: {}: the tag of '{name}' is not seen; it keeps its place in the scene",
                    image.display()
                );
            }
            found.scene.rebased(&scene, &out).save(&out)?;
            let pose = crate::scene::Pose::from_isometry(&found.world_from_camera);
            let report = LocateOut {
                out: out.clone(),
                camera_xyz: pose.xyz,
                camera_rpy: pose.rpy,
                camera_reprojection_px: found.camera_reprojection_px,
                table_tags: found
                    .table_tags
                    .iter()
                    .map(|(f, id)| format!("{f} {id}"))
                    .collect(),
                located: found
                    .objects
                    .iter()
                    .map(|o| LocatedOut {
                        name: o.name.clone(),
                        tag: format!("{} {}", o.family, o.id),
                        from: o.before.xyz,
                        to: o.after.xyz,
                        yaw_deg: o.after.rpy[2].to_degrees(),
                        moved_m: o.moved_m,
                        reprojection_px: o.reprojection_px,
                    })
                    .collect(),
                not_seen: found.not_seen.clone(),
                warnings: found.warnings.clone(),
            };
            if json {
                return print_json(&report);
            }
            println!(
                "wrote {}: {} objects located, {} not seen (camera from {} table tags, {:.2} px)",
                out.display(),
                report.located.len(),
                report.not_seen.len(),
                report.table_tags.len(),
                report.camera_reprojection_px
            );
            for o in &report.located {
                println!(
                    "  {:<14} ({:.3}, {:.3}) -> ({:.3}, {:.3}), yaw {:.1} deg, moved {:.1} cm, {:.2} px",
                    o.name,
                    o.from[0],
                    o.from[1],
                    o.to[0],
                    o.to[1],
                    o.yaw_deg,
                    100.0 * o.moved_m,
                    o.reprojection_px
                );
            }
            Ok(())
        }
        SceneCommand::Info { scene, vocab, json } => {
            let vocab = vocab.load()?;
            let s = Scene::load(&scene, &vocab)?;
            let robot = crate::motion::workbench::load_robot(&s, &scene)?;
            let warnings = crate::motion::workbench::warnings(&s, &robot);
            for w in &warnings {
                eprintln!("warning: {}: {w}", scene.display());
            }
            let out = SceneOut {
                warnings,
                name: s.name.clone(),
                robot: s
                    .robot_urdf(&scene)
                    .map_or_else(|| "builtin".to_string(), |p| p.display().to_string()),
                regions: s.regions.iter().map(|r| r.name.clone()).collect(),
                objects: s
                    .objects
                    .iter()
                    .map(|o| ObjectOut {
                        name: o.name().to_string(),
                        class: o.class.clone(),
                        xyz: o.pose.xyz,
                        graspable: o.graspable,
                        container: o.container,
                        contents: o.contents.as_ref().map(|c| c.class.clone()),
                    })
                    .collect(),
                tasks: s
                    .tasks
                    .iter()
                    .map(|t| TaskOut {
                        name: t.name.clone(),
                        steps: t.steps.clone(),
                        goals: t.goals.len(),
                    })
                    .collect(),
            };
            if json {
                return print_json(&out);
            }
            println!(
                "{}: {} objects, {} regions, robot {}",
                out.name,
                out.objects.len(),
                out.regions.len(),
                out.robot
            );
            for o in &out.objects {
                println!(
                    "  {:<14} {:<8} at ({:.2}, {:.2}, {:.2})",
                    o.name, o.class, o.xyz[0], o.xyz[1], o.xyz[2]
                );
            }
            for t in &out.tasks {
                println!("  task {}: {} ({} goals)", t.name, t.steps, t.goals);
            }
            Ok(())
        }
    }
}
