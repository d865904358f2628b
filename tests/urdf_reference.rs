//! Forward kinematics against yourdfpy (PyPI) on a real third-party URDF with meshes and a
//! mimic joint: example-robot-data's Panda. Every link's pose agrees within 1e-9.

mod common;

use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use sous::motion::robot::Robot;

#[test]
fn forward_kinematics_equals_yourdfpy() {
    // The reference reports where the URDF lives; ask once with no configuration.
    let probe = common::python::run_reference("urdf_fk.py", &json!({"configurations": []}));
    let urdf = PathBuf::from(probe["urdf"].as_str().unwrap());
    let packages = vec![PathBuf::from(probe["package_path"].as_str().unwrap())];
    let robot = Robot::load(&urdf, &packages).expect("load the Panda URDF");
    assert!(
        robot.missing_meshes().is_empty(),
        "meshes resolve through package://: {:?}",
        robot.missing_meshes()
    );
    assert!(
        robot.joints.iter().any(|j| j.mimic.is_some()),
        "the Panda's second finger mimics the first"
    );

    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let active: Vec<usize> = robot.active_joints().to_vec();
    let configurations: Vec<Vec<f64>> = (0..50)
        .map(|_| {
            active
                .iter()
                .map(|&j| {
                    let (lo, hi) = robot.joints[j].limits.unwrap_or((-3.0, 3.0));
                    rng.random_range(lo..=hi)
                })
                .collect()
        })
        .collect();
    let named: Vec<Value> = configurations
        .iter()
        .map(|q| {
            let map: serde_json::Map<String, Value> = active
                .iter()
                .zip(q)
                .map(|(&j, v)| (robot.joints[j].name.clone(), json!(v)))
                .collect();
            Value::Object(map)
        })
        .collect();
    let reference =
        common::python::run_reference("urdf_fk.py", &json!({ "configurations": named }));
    let links: Vec<String> = serde_json::from_value(reference["links"].clone()).unwrap();
    let mut worst = 0.0f64;
    for (q, poses) in configurations
        .iter()
        .zip(reference["poses"].as_array().unwrap())
    {
        let ours = robot.forward(q);
        for (name, expected) in links.iter().zip(poses.as_array().unwrap()) {
            let m = ours[robot.link(name).unwrap()].to_homogeneous();
            let expected: Vec<Vec<f64>> = serde_json::from_value(expected.clone()).unwrap();
            for (r, row) in expected.iter().enumerate() {
                for (c, v) in row.iter().enumerate() {
                    worst = worst.max((m[(r, c)] - v).abs());
                }
            }
        }
    }
    println!(
        "{} links x {} configurations: max abs difference {worst:.2e}",
        links.len(),
        configurations.len()
    );
    assert!(worst < 1e-9, "max abs difference {worst}");
}
