//! sous: a teaching studio that turns cooking instruction videos into robot action sequences.
//!
//! The stages follow the data flow of ARCHITECTURE.md; each is usable headless.

pub mod fsutil;
pub mod media;
pub mod steps;
pub mod lesson;
pub mod data;
pub mod metrics;
pub mod cli;
