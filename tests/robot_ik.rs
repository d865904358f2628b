//! Inverse kinematics of the bundled arm: FK(IK(p)) within 1 mm and 0.01 rad on 1,000 random
//! reachable poses (poses of random joint values within the limits).

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sous::motion::robot::{GRASP_FRAME, IkOptions, Robot};

#[test]
fn ik_round_trip_on_random_reachable_poses() {
    let arm = Robot::bundled_arm();
    let link = arm.link(GRASP_FRAME).unwrap();
    let limits: Vec<(f64, f64)> = arm
        .active_joints()
        .iter()
        .map(|&j| arm.joints[j].limits.unwrap())
        .collect();
    let seed: Vec<f64> = limits.iter().map(|(lo, hi)| 0.5 * (lo + hi)).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(1000);
    let (mut reached, mut iterations) = (0, 0);
    let trials = 1000;
    for _ in 0..trials {
        let q: Vec<f64> = limits
            .iter()
            .map(|(lo, hi)| rng.random_range(*lo..=*hi))
            .collect();
        let target = arm.forward(&q)[link];
        let solution = arm.inverse(
            link,
            &Vector3::zeros(),
            &target,
            &seed,
            &IkOptions::default(),
        );
        iterations += solution.iterations;
        let pose = arm.forward(&solution.q)[link];
        let dp = (pose.translation.vector - target.translation.vector).norm();
        let dr = (target.rotation * pose.rotation.inverse()).angle();
        if dp < 1e-3 && dr < 0.01 {
            reached += 1;
        }
        assert_eq!(
            solution.converged,
            solution.position_error < 1e-4 && solution.orientation_error < 1e-3
        );
        for (v, (lo, hi)) in solution.q.iter().zip(&limits) {
            assert!(*lo <= *v && *v <= *hi, "joint limits are honoured");
        }
    }
    let rate = reached as f64 / trials as f64;
    println!(
        "IK reached {reached} of {trials} random reachable poses ({:.1} %), {:.1} iterations on average",
        100.0 * rate,
        iterations as f64 / trials as f64
    );
    assert!(rate >= 0.98, "success rate {rate}");
}
