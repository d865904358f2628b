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
        /// The scene file (sous.scene/1).
        scene: PathBuf,
        #[command(flatten)]
        vocab: VocabArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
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
