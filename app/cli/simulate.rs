use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use clap::Args;

use super::print_json;
use super::vocab::VocabArgs;
use crate::motion::planner::{Plan, PlanOptions};
use crate::scene::Scene;
use crate::sim::lesson::rehearse_lesson;
use crate::sim::{SimOptions, simulate_with_progress};

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  sous plan --scene assets/scenes/kitchen.json --task cereal --out plan.json\n  \
sous simulate --scene assets/scenes/kitchen.json --plan plan.json --task cereal --record states.jsonl\n  \
sous simulate --lesson assets/lessons/cereal --segment 1"
)]
pub struct SimulateArgs {
    /// The scene (sous.scene/1), or `sous:kitchen` for the bundled kitchen; with --lesson,
    /// instead of the lesson's own.
    #[arg(long, required_unless_present = "lesson", value_parser = super::scene_arg)]
    scene: Option<PathBuf>,
    /// The plan to play (written by `sous plan --out`).
    #[arg(long, required_unless_present = "lesson")]
    plan: Option<PathBuf>,
    /// Plan and play a lesson's steps in its scene instead: all of them (judged by the
    /// lesson's task), or with --segment one segment's, from where the segments before it
    /// leave the kitchen.
    #[arg(long, conflicts_with = "plan")]
    lesson: Option<PathBuf>,
    /// The segment of --lesson, numbered from 1 as `sous lesson info` and the studio number
    /// them.
    #[arg(long, requires = "lesson", value_parser = super::from_one)]
    segment: Option<usize>,
    /// Judge success by this task's goals (default: every step must succeed).
    #[arg(long)]
    task: Option<String>,
    #[command(flatten)]
    vocab: VocabArgs,
    /// Physics steps per second.
    #[arg(long, default_value_t = 240.0)]
    hz: f64,
    /// Seed of the particles' start positions.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Particles in every object that holds something (default: the scene's counts).
    #[arg(long)]
    particles: Option<u32>,
    /// Write the states (JSON lines: a header, then one state per frame) for `sous render --sim`.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Frames per second of the record.
    #[arg(long, default_value_t = 30.0)]
    record_fps: f64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    if !(args.record_fps.is_finite() && args.record_fps > 0.0 && args.record_fps <= 240.0) {
        anyhow::bail!("--record-fps must be in (0, 240], got {}", args.record_fps);
    }
    if args.particles == Some(0) {
        anyhow::bail!("--particles must be at least 1");
    }
    let max = crate::limits::PARTICLES;
    if let Some(n) = args.particles.filter(|&n| n as usize > max) {
        anyhow::bail!("--particles {n}: the simulator takes at most {max} in one container");
    }
    let vocab = args.vocab.load()?;
    let options = SimOptions {
        hz: args.hz,
        seed: args.seed,
        particles: args.particles,
        record_hz: args.record_fps,
        ..SimOptions::default()
    };
    let (scene_path, scene, robot, plan, lesson_task) = match &args.lesson {
        Some(lesson) => {
            let r = rehearse_lesson(
                lesson,
                args.segment,
                Arc::new(vocab),
                None,
                args.scene.as_deref(),
                &options,
            )?;
            super::plan::warn_start_failure(lesson, args.segment, r.start_failure.as_ref());
            let plan = r
                .workbench
                .plan(&r.steps, Some(&r.start), PlanOptions::default())
                .map_err(|e| anyhow::anyhow!("{}: {e}", lesson.display()))?;
            let wb = r.workbench;
            (wb.scene_path, r.start, wb.robot, plan, r.task)
        }
        None => {
            let path = args.scene.clone().unwrap_or_default();
            let scene = Scene::load(&path, &vocab)?;
            let robot = crate::motion::workbench::load_robot(&scene, &path)?;
            let plan = Plan::load(&args.plan.clone().unwrap_or_default())?;
            (path, scene, robot, plan, None)
        }
    };
    let task = args.task.clone().or(lesson_task);
    let mut record = args
        .record
        .as_deref()
        .map(crate::fsutil::AtomicFile::create)
        .transpose()?;
    let mut writer = record.as_mut().map(|f| BufWriter::new(f.file()));
    let report = simulate_with_progress(
        &scene,
        &robot,
        &plan,
        task.as_deref(),
        &options,
        writer.as_mut().map(|w| w as &mut dyn Write),
        &crate::progress::Progress::new("simulating", 0, "physics steps"),
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", scene_path.display()))?;
    if let (Some(mut writer), Some(path)) = (writer, &args.record) {
        writer
            .flush()
            .with_context(|| format!("{}: cannot write the record", path.display()))?;
    }
    if let Some(file) = record {
        file.commit(crate::fsutil::AtomicOptions::default())?;
    }
    if args.json {
        print_json(&report)?;
    } else {
        for s in &report.steps {
            match &s.reason {
                None => println!("  {}. {}: ok", s.index + 1, s.step),
                Some(r) => println!("  {}. {}: {r}", s.index + 1, s.step),
            }
        }
        for g in &report.goals {
            match &g.reason {
                None => println!("  goal {}: ok", g.goal),
                Some(r) => println!("  goal {}: {r}", g.goal),
            }
        }
        for w in &report.warnings {
            println!("  warning: {w}");
        }
        println!(
            "{}: {} physics steps over {:.1} s",
            if report.success { "success" } else { "failure" },
            report.physics_steps,
            report.duration_secs
        );
    }
    if !report.success {
        let what = match &report.task {
            Some(t) => format!("the task '{t}' failed"),
            None => "a step failed".into(),
        };
        let reasons: Vec<String> = report
            .steps
            .iter()
            .filter_map(|s| {
                s.reason
                    .as_ref()
                    .map(|r| format!("step {} '{}': {r}", s.index, s.step))
            })
            .chain(
                report
                    .goals
                    .iter()
                    .filter_map(|g| g.reason.as_ref().map(|r| format!("goal {}: {r}", g.goal))),
            )
            .collect();
        let source = args
            .plan
            .as_deref()
            .or(args.lesson.as_deref())
            .unwrap_or(&scene_path);
        anyhow::bail!("{}: {what}: {}", source.display(), reasons.join("; "));
    }
    Ok(())
}
