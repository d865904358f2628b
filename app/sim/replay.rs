//! A plan replayed without physics: the arm at the planned joints, an object moving with the
//! hand from the moment the fingers close on it until they open, contents moving with their
//! object. What `sous render --plan` shows; the simulator says what really happens.

use nalgebra::{Isometry3, Point3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::state::{ObjectState, ParticleGroup, WorldState};
use super::world;
use crate::motion::planner::Plan;
use crate::motion::robot::Robot;
use crate::scene::Scene;

/// The kitchen at time `t` of a plan. `seed` places the particles as the simulator does.
pub fn state_at(
    scene: &Scene,
    robot: &Robot,
    plan: &Plan,
    t: f64,
    seed: u64,
) -> Result<WorldState, String> {
    let grasp_link = robot
        .link(&scene.robot.grasp_frame)
        .ok_or_else(|| format!("the robot has no link '{}'", scene.robot.grasp_frame))?;
    let base = scene.robot.base.isometry();
    let start: Vec<Isometry3<f64>> = scene.objects.iter().map(|o| o.pose.isometry()).collect();
    let mut poses = start.clone();
    // (object, object pose in the grasp frame)
    let mut held: Option<(usize, Isometry3<f64>)> = None;
    let mut prev = plan.trajectory.first().map_or(0.0, |s| s.gripper);
    for s in plan.trajectory.iter().take_while(|s| s.t <= t) {
        let hand = base * robot.forward(&s.q)[grasp_link];
        if let Some((o, rel)) = held {
            poses[o] = hand * rel;
        }
        if held.is_none() && s.gripper < prev - 1e-6 {
            let p = Point3::from(hand.translation.vector);
            held = super::graspable_at(scene, &poses, &p).map(|i| (i, hand.inverse() * poses[i]));
        } else if s.gripper > prev + 1e-6 {
            held = None;
        }
        prev = s.gripper;
    }
    let (q, gripper) = plan.sample_at(t);
    if let Some((o, rel)) = held {
        poses[o] = base * robot.forward(&q)[grasp_link] * rel;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut particles = Vec::new();
    for (i, o) in scene.objects.iter().enumerate() {
        let Some(contents) = &o.contents else {
            continue;
        };
        let moved = poses[i] * start[i].inverse();
        let positions = world::fill_positions(o, contents.particles, &mut rng)
            .unwrap_or_default()
            .into_iter()
            .map(|p| {
                let p = moved * p;
                [p.x as f32, p.y as f32, p.z as f32]
            })
            .collect();
        particles.push(ParticleGroup {
            source: o.name().to_string(),
            class: contents.class.clone(),
            radius_m: world::PARTICLE_RADIUS_M,
            positions,
        });
    }
    Ok(WorldState {
        t,
        q,
        gripper,
        objects: scene
            .objects
            .iter()
            .zip(&poses)
            .map(|(o, p)| ObjectState::from_pose(o.name(), p))
            .collect(),
        particles,
    })
}
