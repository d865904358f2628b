use std::path::{Path, PathBuf};

use clap::Subcommand;
use serde::Serialize;

use super::print_json;
use crate::fsutil::{AtomicOptions, parse_json, read_text, write_atomic};
use crate::motion::dmp::{
    CARTESIAN_DMP_FORMAT, CartesianDmp, Dmp, DmpError, FitOptions, Trajectory,
};

/// A DMP file of either kind.
enum AnyDmp {
    Discrete(Dmp),
    Cartesian(CartesianDmp),
}

#[derive(Debug, Subcommand)]
pub enum DmpCommand {
    /// Learn a DMP from a demonstration CSV (`t,<dimension names>`, strictly increasing times).
    #[command(
        after_help = "Examples:\n  sous dmp fit --demo demo.csv --weights 20 --out pick.json\n  sous dmp fit --demo pose_demo.csv --weights 20 --cartesian --out pick_pose.json"
    )]
    Fit {
        /// The demonstration: header `t,<names>`, then one row per sample.
        #[arg(long)]
        demo: PathBuf,
        /// Basis functions per dimension.
        #[arg(long, value_parser = clap::value_parser!(u32).range(2..))]
        weights: u32,
        /// An end-effector pose demonstration (x, y, z, qw, qx, qy, qz): a Cartesian DMP.
        #[arg(long)]
        cartesian: bool,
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
        #[arg(long, allow_negative_numbers = true)]
        time: Option<f64>,
        /// Time step in seconds.
        #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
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

fn load_dmp(path: &Path) -> Result<AnyDmp, DmpError> {
    let invalid = |message: String| DmpError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let text = read_text(path, crate::limits::SKILLS)?;
    let value: serde_json::Value = parse_json(&text).map_err(|e| invalid(e.to_string()))?;
    let dmp = if value.get("format").and_then(|f| f.as_str()) == Some(CARTESIAN_DMP_FORMAT) {
        let dmp: CartesianDmp = parse_json(&text).map_err(|e| invalid(e.to_string()))?;
        dmp.validate().map_err(invalid)?;
        AnyDmp::Cartesian(dmp)
    } else {
        let dmp: Dmp = parse_json(&text).map_err(|e| invalid(e.to_string()))?;
        dmp.validate().map_err(invalid)?;
        AnyDmp::Discrete(dmp)
    };
    Ok(dmp)
}

pub fn run(cmd: DmpCommand) -> anyhow::Result<()> {
    match cmd {
        DmpCommand::Fit {
            demo,
            weights,
            cartesian,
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
            let in_demo = |e: DmpError| anyhow::anyhow!("{}: {e}", demo.display());
            let (text, execution_time, start, goal) = if cartesian {
                let dmp =
                    CartesianDmp::fit(&trajectory, weights as usize, &options).map_err(in_demo)?;
                (
                    serde_json::to_string_pretty(&dmp)?,
                    dmp.execution_time,
                    dmp.start,
                    dmp.goal,
                )
            } else {
                let dmp = Dmp::fit(&trajectory, weights as usize, &options).map_err(in_demo)?;
                (
                    serde_json::to_string_pretty(&dmp)?,
                    dmp.execution_time,
                    dmp.start,
                    dmp.goal,
                )
            };
            write_atomic(&out, (text + "\n").as_bytes(), AtomicOptions::default())?;
            let summary = FitOut {
                dims: trajectory.dims(),
                weights_per_dim: weights,
                execution_time,
                start: &start,
                goal: &goal,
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
            if !(dt.is_finite() && dt > 0.0) {
                anyhow::bail!("--dt must be a time step in seconds > 0, got {dt}");
            }
            if let Some(t) = time
                && !(t.is_finite() && t > 0.0)
            {
                anyhow::bail!("--time must be a duration in seconds > 0, got {t}");
            }
            let trajectory = match load_dmp(&dmp)? {
                AnyDmp::Discrete(m) => m.rollout(
                    start.as_deref().unwrap_or(&m.start),
                    goal.as_deref().unwrap_or(&m.goal),
                    time.unwrap_or(m.execution_time),
                    dt,
                )?,
                AnyDmp::Cartesian(m) => m.rollout(
                    start.as_deref().unwrap_or(&m.start),
                    goal.as_deref().unwrap_or(&m.goal),
                    time.unwrap_or(m.execution_time),
                    dt,
                )?,
            };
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
