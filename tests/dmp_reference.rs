//! DMP fit and rollout against movement_primitives (PyPI) on the same demonstrations,
//! weights, starts, goals and times: equal within 1e-6.

mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use sous::motion::dmp::{CartesianDmp, Dmp, FitOptions, Trajectory, quat_exp, quat_mul};

struct Case {
    cartesian: bool,
    demo: Trajectory,
    weights: usize,
    start: Vec<f64>,
    goal: Vec<f64>,
    time: f64,
    dt: f64,
}

fn cases() -> Vec<Case> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut out = Vec::new();
    for (dims, weights, samples, uniform, time, dt) in [
        (1, 10, 101, true, 1.0, 0.01),
        (3, 5, 60, false, 2.0, 0.01),
        (7, 20, 200, true, 1.5, 0.01),
        (2, 30, 150, false, 3.0, 0.02),
        (6, 10, 80, true, 0.5, 0.005),
    ] {
        let duration: f64 = rng.random_range(0.5..3.0);
        let mut times: Vec<f64> = if uniform {
            (0..samples)
                .map(|i| duration * i as f64 / (samples - 1) as f64)
                .collect()
        } else {
            let mut acc = 0.0;
            let mut ts: Vec<f64> = (0..samples)
                .map(|_| {
                    let t = acc;
                    acc += rng.random_range(0.5..1.5);
                    t
                })
                .collect();
            let last = *ts.last().unwrap();
            ts.iter_mut().for_each(|t| *t *= duration / last);
            ts
        };
        times[0] = 0.0;
        let phases: Vec<(f64, f64, f64)> = (0..dims)
            .map(|_| {
                (
                    rng.random_range(-1.0..1.0),
                    rng.random_range(0.5..4.0),
                    rng.random_range(0.0..3.0),
                )
            })
            .collect();
        let rows: Vec<Vec<f64>> = times
            .iter()
            .map(|&t| {
                phases
                    .iter()
                    .map(|(a, w, p)| a * (w * t / duration + p).sin() + 0.3 * t)
                    .collect()
            })
            .collect();
        let demo = Trajectory {
            names: (0..dims).map(|d| format!("q{d}")).collect(),
            times,
            rows,
        };
        let start: Vec<f64> = demo.rows[0]
            .iter()
            .map(|v| v + rng.random_range(-0.2..0.2))
            .collect();
        let goal: Vec<f64> = demo
            .rows
            .last()
            .unwrap()
            .iter()
            .map(|v| v + rng.random_range(-0.5..0.5))
            .collect();
        out.push(Case {
            cartesian: false,
            demo,
            weights,
            start,
            goal,
            time,
            dt,
        });
    }
    // Cartesian: a position path and a turning orientation, to new poses.
    for (weights, samples, time, dt, turn) in [
        (10, 101, 1.0, 0.01, 1.5),
        (25, 240, 2.0, 0.01, 2.8),
        (6, 50, 0.8, 0.02, 0.7),
    ] {
        let duration: f64 = rng.random_range(0.8..2.5);
        let axis: [f64; 3] = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(0.2..1.0),
        ];
        let norm = axis.iter().map(|a| a * a).sum::<f64>().sqrt();
        let q0 = quat_exp(&[0.3, -0.2, 0.1]);
        let times: Vec<f64> = (0..samples)
            .map(|i| duration * i as f64 / (samples - 1) as f64)
            .collect();
        let rows: Vec<Vec<f64>> = times
            .iter()
            .map(|&t| {
                let s = t / duration;
                let a = turn * s * s * (3.0 - 2.0 * s);
                let q = quat_mul(
                    &quat_exp(&[axis[0] / norm * a, axis[1] / norm * a, axis[2] / norm * a]),
                    &q0,
                );
                vec![
                    0.4 + 0.2 * s,
                    0.1 * (4.0 * s).sin(),
                    0.3 + 0.15 * s * s,
                    q[0],
                    q[1],
                    q[2],
                    q[3],
                ]
            })
            .collect();
        let names = ["x", "y", "z", "qw", "qx", "qy", "qz"]
            .map(String::from)
            .to_vec();
        let demo = Trajectory { names, times, rows };
        let end = demo.rows.last().unwrap().clone();
        let mut start = demo.rows[0].clone();
        start[0] += 0.05;
        let qg = quat_mul(
            &quat_exp(&[0.2, 0.1, -0.3]),
            &[end[3], end[4], end[5], end[6]],
        );
        let mut goal = end;
        goal[1] -= 0.1;
        goal[3..].copy_from_slice(&qg);
        out.push(Case {
            cartesian: true,
            demo,
            weights,
            start,
            goal,
            time,
            dt,
        });
    }
    out
}

#[test]
fn rollouts_equal_movement_primitives() {
    let cases = cases();
    let request = json!({"cases": cases.iter().map(|c| json!({
        "times": c.demo.times, "rows": c.demo.rows, "weights": c.weights,
        "start": c.start, "goal": c.goal, "time": c.time, "dt": c.dt, "cartesian": c.cartesian,
    })).collect::<Vec<_>>()});
    let reference = common::python::run_reference("dmp_rollout.py", &request);
    for (i, (case, expected)) in cases
        .iter()
        .zip(reference["results"].as_array().unwrap())
        .enumerate()
    {
        let options = FitOptions::default();
        let ours = if case.cartesian {
            let dmp = CartesianDmp::fit(&case.demo, case.weights, &options).unwrap();
            dmp.rollout(&case.start, &case.goal, case.time, case.dt)
                .unwrap()
        } else {
            let dmp = Dmp::fit(&case.demo, case.weights, &options).unwrap();
            dmp.rollout(&case.start, &case.goal, case.time, case.dt)
                .unwrap()
        };
        let times: Vec<f64> = serde_json::from_value(expected["times"].clone()).unwrap();
        let rows: Vec<Vec<f64>> = serde_json::from_value(expected["rows"].clone()).unwrap();
        assert_eq!(ours.times.len(), times.len(), "case {i}: row count");
        let mut worst = 0.0f64;
        for (a, b) in ours.times.iter().zip(&times) {
            worst = worst.max((a - b).abs());
        }
        for (a, b) in ours.rows.iter().zip(&rows) {
            for (x, y) in a.iter().zip(b) {
                worst = worst.max((x - y).abs());
            }
        }
        assert!(worst < 1e-6, "case {i}: max abs difference {worst}");
        println!(
            "case {i} (cartesian {}): {} dims, {} weights, {} rows, max abs difference {worst:.2e}",
            case.cartesian,
            case.demo.dims(),
            case.weights,
            rows.len()
        );
    }
}
