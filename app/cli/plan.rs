use std::path::PathBuf;
use std::sync::Arc;

use clap::Args;

use super::print_json;
use super::vocab::VocabArgs;
use crate::fsutil::{AtomicOptions, write_atomic};
use crate::motion::planner::PlanOptions;
use crate::motion::workbench::Workbench;
use crate::sim::lesson::rehearse_lesson;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  sous plan --scene assets/scenes/kitchen.json --task cereal --out plan.json --csv cereal.csv\n  \
sous plan --scene assets/scenes/kitchen.json --steps \"take cup, put cup tray\" --out plan.json --json\n  \
sous plan --lesson assets/lessons/cereal --segment 1 --out plan.json"
)]
pub struct PlanArgs {
    /// The scene (sous.scene/1), or `sous:kitchen` for the bundled kitchen; with --lesson,
    /// instead of the lesson's own.
    #[arg(long, required_unless_present = "lesson", value_parser = super::scene_arg)]
    scene: Option<PathBuf>,
    /// The steps, `take bowl, pour milk bowl`.
    #[arg(long, required_unless_present_any = ["task", "lesson"], conflicts_with = "task")]
    steps: Option<String>,
    /// Plan a lesson's steps in its scene instead: all of them, or with --segment one
    /// segment's, from where the segments before it leave the kitchen.
    #[arg(long, conflicts_with_all = ["steps", "task"])]
    lesson: Option<PathBuf>,
    /// The segment of --lesson, numbered from 1 as `sous lesson info` and the studio number
    /// them.
    #[arg(long, requires = "lesson", value_parser = super::from_one)]
    segment: Option<usize>,
    /// Plan the correct steps of one of the scene's tasks.
    #[arg(long)]
    task: Option<String>,
    /// A skill library folder (skills.json, verbs.json, demonstrations); default: the bundled one.
    #[arg(long)]
    skills: Option<PathBuf>,
    #[command(flatten)]
    vocab: VocabArgs,
    /// Sample period of the trajectory in seconds.
    #[arg(long, default_value_t = 0.02)]
    dt: f64,
    /// Where to write the plan (JSON: steps, skill calls, trajectory, warnings).
    #[arg(long)]
    out: PathBuf,
    /// Also write the joint trajectory as CSV (t, one column per joint, gripper).
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Print the plan's summary as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: PlanArgs) -> anyhow::Result<()> {
    if !(args.dt > 0.0 && args.dt <= 0.1) {
        anyhow::bail!("--dt must be in (0, 0.1] seconds, got {}", args.dt);
    }
    let vocab = Arc::new(args.vocab.load()?);
    let (workbench, start, lesson_steps) = match &args.lesson {
        Some(lesson) => {
            let r = rehearse_lesson(
                lesson,
                args.segment,
                vocab,
                args.skills.as_deref(),
                args.scene.as_deref(),
                &crate::sim::SimOptions::default(),
            )?;
            warn_start_failure(lesson, args.segment, r.start_failure.as_ref());
            (r.workbench, Some(r.start), Some(r.steps))
        }
        None => {
            let path = args.scene.clone().unwrap_or_default();
            (
                Workbench::load(&path, vocab, args.skills.as_deref())?,
                None,
                None,
            )
        }
    };
    let scene = start.as_ref().unwrap_or(&workbench.scene);
    let scene_path = &workbench.scene_path;
    for w in crate::motion::workbench::warnings(scene, &workbench.robot) {
        eprintln!("warning: {}: {w}", scene_path.display());
    }
    let steps = match (&args.steps, &args.task) {
        _ if lesson_steps.is_some() => lesson_steps.unwrap_or_default(),
        (Some(s), _) => s.clone(),
        (None, Some(task)) => {
            let names: Vec<&str> = scene.tasks.iter().map(|t| t.name.as_str()).collect();
            scene
                .task(task)
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "{}: no task '{task}' (tasks: {})",
                        scene_path.display(),
                        names.join(", ")
                    )
                })?
                .steps
                .clone()
        }
        (None, None) => anyhow::bail!("give --steps or --task"),
    };
    let plan = workbench
        .plan(&steps, Some(scene), PlanOptions { dt: args.dt })
        .map_err(|e| {
            // A step that does not read is the steps' fault: named where they came from.
            let from = match (&e, &args.lesson, &args.steps) {
                (crate::motion::planner::PlanError::Steps(_), Some(lesson), _) => {
                    lesson.display().to_string()
                }
                (crate::motion::planner::PlanError::Steps(_), None, Some(_)) => {
                    "--steps".to_string()
                }
                _ => scene_path.display().to_string(),
            };
            anyhow::anyhow!("{from}: {e}")
        })?;
    write_atomic(
        &args.out,
        (serde_json::to_string_pretty(&plan)? + "\n").as_bytes(),
        AtomicOptions::default(),
    )?;
    if let Some(csv) = &args.csv {
        write_atomic(csv, plan.to_csv().as_bytes(), AtomicOptions::default())?;
    }
    let duration = plan.trajectory.last().map_or(0.0, |s| s.t);
    if args.json {
        print_json(&serde_json::json!({
            "success": plan.success,
            "steps": plan.steps,
            "skill_calls": plan.skill_calls,
            "samples": plan.trajectory.len(),
            "duration_secs": duration,
            "warnings": plan.warnings,
            "out": args.out,
        }))?;
    } else {
        for s in &plan.steps {
            match &s.reason {
                None => println!("  {}. {}: ok", s.index + 1, s.step),
                Some(r) => println!("  {}. {}: {r}", s.index + 1, s.step),
            }
        }
        for w in &plan.warnings {
            println!("  warning: {w}");
        }
        println!(
            "{} samples over {duration:.1} s; wrote {}",
            plan.trajectory.len(),
            args.out.display()
        );
    }
    if !plan.success {
        let failed: Vec<String> = plan
            .steps
            .iter()
            .filter(|s| !s.ok)
            .map(|s| format!("{}. '{}'", s.index + 1, s.step))
            .collect();
        let from = args.lesson.as_deref().unwrap_or(scene_path);
        anyhow::bail!(
            "{}: steps the robot cannot do: {} (see {})",
            from.display(),
            failed.join(", "),
            args.out.display()
        );
    }
    Ok(())
}

/// Says on stderr that an earlier segment failed, so this one starts before it.
pub(super) fn warn_start_failure(
    lesson: &std::path::Path,
    segment: Option<usize>,
    failure: Option<&crate::sim::lesson::SegmentFailure>,
) {
    if let (Some(n), Some(f)) = (segment, failure) {
        eprintln!(
            "warning: {}: segment {} failed ({}); segment {} starts from the state before it",
            lesson.display(),
            f.segment + 1,
            f.reason,
            n + 1
        );
    }
}
