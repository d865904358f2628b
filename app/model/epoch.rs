//! What a training run is and what it records an epoch: the mode and train.jsonl's lines
//! (read by the plot of the losses).

use serde::Serialize;

use crate::metrics::Scores;

/// What is trained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The action decoder alone, on clips with actions.
    Baseline,
    /// Actions and captions (L_mt) on every clip that has either.
    Multitask,
    /// L_mt plus L_weak through the frozen semantic classifier.
    Weak,
}

/// One epoch's record in train.jsonl.
#[derive(Debug, Clone, Serialize)]
pub struct EpochLog {
    pub epoch: usize,
    pub mode: Mode,
    pub loss: f64,
    pub loss_actions: f64,
    pub loss_captions: f64,
    pub loss_weak: f64,
    /// The learning rate of the epoch's last batch.
    pub lr: f64,
    pub val: Option<Scores>,
    pub best: bool,
}
