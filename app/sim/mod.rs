//! The kitchen world: a rapier3d simulation of a plan in a scene, with success checks.

pub mod state;

pub use state::{ObjectState, ParticleGroup, WorldState};
