//! sous: a teaching studio that turns cooking instruction videos into robot action sequences.
//!
//! The stages follow the data flow of ARCHITECTURE.md; each is usable headless.

pub mod bench;
pub mod bundle;
pub mod cli;
pub mod data;
pub mod desktop;
pub mod features;
pub mod fsutil;
pub mod geometry;
pub mod lesson;
pub mod limits;
pub mod media;
pub mod metrics;
pub mod model;
pub mod motion;
pub mod paths;
pub mod progress;
pub mod render;
pub mod scene;
pub mod session;
pub mod settings;
pub mod sim;
pub mod steps;
pub mod tags;
pub mod ui;
