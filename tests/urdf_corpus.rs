//! Every URDF of pybullet_data (PyPI pybullet) and example-robot-data (PyPI) that yourdfpy
//! loads, loaded by sous with the same forward kinematics: every link's pose within 1e-9 on
//! seeded random configurations. scripts/setup installs both packages into target/pyref.

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde_json::json;
use sous::motion::robot::Robot;

#[derive(Default, Debug)]
struct Counts {
    files: usize,
    yourdfpy: usize,
    sous: usize,
    both: usize,
}

#[test]
fn every_urdf_that_yourdfpy_loads_sous_loads_with_the_same_forward_kinematics() {
    let reference =
        common::python::run_reference("urdf_corpus.py", &json!({"configurations": 3, "seed": 7}));
    let packages: Vec<PathBuf> =
        serde_json::from_value(reference["package_paths"].clone()).unwrap();
    let roots: BTreeMap<String, PathBuf> =
        serde_json::from_value(reference["roots"].clone()).unwrap();
    let files = reference["files"].as_array().unwrap();
    let mut counts: BTreeMap<String, Counts> = BTreeMap::new();
    let mut refused = Vec::new();
    let mut differ = Vec::new();
    let mut worst = (0.0f64, String::new());
    for f in files {
        let path = PathBuf::from(f["path"].as_str().unwrap());
        let collection = f["collection"].as_str().unwrap().to_string();
        let name = path
            .strip_prefix(&roots[&collection])
            .unwrap_or(&path)
            .display()
            .to_string();
        let c = counts.entry(collection.clone()).or_default();
        c.files += 1;
        let theirs = f["loaded"] == true;
        let ours = Robot::load(&path, &packages);
        c.yourdfpy += usize::from(theirs);
        c.sous += usize::from(ours.is_ok());
        let robot = match (theirs, ours) {
            (true, Ok(robot)) => {
                c.both += 1;
                robot
            }
            // A robot without a link (pybullet_data's deformable torus): yourdfpy takes it,
            // urdfdom and sous refuse it.
            (true, Err(e))
                if f["links"].as_array().is_some_and(|l| l.is_empty())
                    && e.to_string().contains("no link") =>
            {
                continue;
            }
            (true, Err(e)) => {
                refused.push(format!("{collection}/{name}: {e}"));
                continue;
            }
            _ => continue,
        };
        let links: Vec<String> = serde_json::from_value(f["links"].clone()).unwrap();
        let configurations = f["configurations"].as_array().unwrap();
        for (cfg, poses) in configurations.iter().zip(f["poses"].as_array().unwrap()) {
            let q: Vec<f64> = robot
                .active_joints()
                .iter()
                .map(|&j| cfg[&robot.joints[j].name].as_f64().unwrap_or(0.0))
                .collect();
            let fk = robot.forward(&q);
            let mut file_worst = 0.0f64;
            for (link, expected) in links.iter().zip(poses.as_array().unwrap()) {
                let Some(i) = robot.link(link) else {
                    differ.push(format!("{collection}/{name}: no link '{link}'"));
                    continue;
                };
                let m = fk[i].to_homogeneous();
                for (k, v) in expected.as_array().unwrap().iter().enumerate() {
                    let d = (m[(k / 4, k % 4)] - v.as_f64().unwrap()).abs();
                    file_worst = file_worst.max(d);
                }
            }
            if file_worst > worst.0 {
                worst = (file_worst, format!("{collection}/{name}"));
            }
            if file_worst > 1e-9 {
                differ.push(format!(
                    "{collection}/{name}: a link pose differs by {file_worst:.2e}"
                ));
                break;
            }
        }
    }
    for (collection, c) in &counts {
        println!(
            "{collection}: {} URDFs; yourdfpy loads {}, sous {}, both {}",
            c.files, c.yourdfpy, c.sous, c.both
        );
    }
    println!(
        "largest difference in a link pose: {:.2e} ({})",
        worst.0, worst.1
    );
    assert!(
        refused.is_empty() && differ.is_empty(),
        "{} URDFs yourdfpy loads that sous refuses:\n{}\n{} whose forward kinematics differ:\n{}",
        refused.len(),
        refused.join("\n"),
        differ.len(),
        differ.join("\n")
    );
    assert!(counts.values().map(|c| c.both).sum::<usize>() > 1100);
}
