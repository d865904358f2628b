use std::path::{Path, PathBuf};

use clap::Subcommand;
use serde::Serialize;

use super::print_json;
use crate::fsutil::{AtomicOptions, parse_json, read_text, write_atomic};
use crate::motion::dmp::{Dmp, DmpError, FitOptions, Trajectory};

#[derive(Debug, Subcommand)]
pub enum DmpCommand {
    /// Learn a DMP from a demonstration CSV (`t,<dimension names>`, strictly increasing times).
    #[command(after_help = "Example:\n  sous dmp fit --demo demo.csv --weights 20 --out pick.json")]
    Fit {
        /// The demonstration: header `t,<names>`, then one row per sample.
        #[arg(long)]
        demo: PathBuf,
        /// Basis functions per dimension.
        #[arg(long, value_parser = clap::value_parser!(u32).range(2..))]
        weights: u32,
        /// Scale the forcing term by (g - y0), so new goals stretch or mirror the shape.
        #[arg(long)]
        amplitude_scaling: bool,
        /// Ridge regularisation of the least-squares fit.
        #[arg(long, default_value_t = 0.0)]
        regularization: f64,
        /// Where to write the DMP (JSON).
        #[arg(long)]
        out: PathBuf,
        /// Print a JSON summary.
        #[arg(long)]
        json: bool,
    },
    /// Run a DMP from a start to a goal and write the trajectory as CSV.
    #[command(
        after_help = "Example:\n  sous dmp rollout --dmp pick.json --goal 0.5,0.1,0.2 --time 2 --dt 0.01 --out traj.csv"
    )]
    Rollout {
        /// A DMP written by `sous dmp fit`.
        #[arg(long)]
        dmp: PathBuf,
        /// Start values, comma-separated (default: the demonstration's start).
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        start: Option<Vec<f64>>,
        /// Goal values, comma-separated (default: the demonstration's goal).
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        goal: Option<Vec<f64>>,
        /// Execution time in seconds (default: the demonstration's duration).
        #[arg(long)]
        time: Option<f64>,
        /// Time step in seconds.
        #[arg(long, default_value_t = 0.01)]
        dt: f64,
        /// Where to write the trajectory (CSV, the demonstration's layout).
        #[arg(long)]
        out: PathBuf,
        /// Print a JSON summary.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Serialize)]
struct FitOut<'a> {
    dims: usize,
    weights_per_dim: u32,
    execution_time: f64,
    start: &'a [f64],
    goal: &'a [f64],
    out: &'a PathBuf,
}

#[derive(Serialize)]
struct RolloutOut<'a> {
    rows: usize,
    end: &'a [f64],
    out: &'a PathBuf,
}

fn load_dmp(path: &Path) -> Result<Dmp, DmpError> {
    let text = read_text(path)?;
    let dmp: Dmp = parse_json(&text).map_err(|e| DmpError::Invalid {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    dmp.validate().map_err(|message| DmpError::Invalid {
        path: path.to_path_buf(),
        message,
    })?;
    Ok(dmp)
}

pub fn run(cmd: DmpCommand) -> anyhow::Result<()> {
    match cmd {
        DmpCommand::Fit {
            demo,
            weights,
            amplitude_scaling,
            regularization,
            out,
            json,
        } => {
            let trajectory = Trajectory::read_csv(&demo)?;
            let options = FitOptions {
                amplitude_scaling,
                regularization,
                ..FitOptions::default()
            };
            let dmp = Dmp::fit(&trajectory, weights as usize, &options)
                .map_err(|e| anyhow::anyhow!("{}: {e}", demo.display()))?;
            let text = serde_json::to_string_pretty(&dmp)? + "\n";
            write_atomic(&out, text.as_bytes(), AtomicOptions::default())?;
            let summary = FitOut {
                dims: dmp.dims(),
                weights_per_dim: weights,
                execution_time: dmp.execution_time,
                start: &dmp.start,
                goal: &dmp.goal,
                out: &out,
            };
            if json {
                return print_json(&summary);
            }
            println!(
                "fitted {} dimensions x {weights} weights over {} s; wrote {}",
                summary.dims,
                summary.execution_time,
                out.display()
            );
            Ok(())
        }
        DmpCommand::Rollout {
            dmp,
            start,
            goal,
            time,
            dt,
            out,
            json,
        } => {
            let model = load_dmp(&dmp)?;
            let start = start.unwrap_or_else(|| model.start.clone());
            let goal = goal.unwrap_or_else(|| model.goal.clone());
            let trajectory =
                model.rollout(&start, &goal, time.unwrap_or(model.execution_time), dt)?;
            trajectory.write_csv(&out)?;
            let summary = RolloutOut {
                rows: trajectory.times.len(),
                end: trajectory.rows.last().map_or(&[], |r| r),
                out: &out,
            };
            if json {
                return print_json(&summary);
            }
            println!("wrote {} rows to {}", summary.rows, out.display());
            Ok(())
        }
    }
}
