//! Benchmarks that reproduce the paper's experiments: the text branch on EPIC-KITCHENS-100
//! narrations (`epic`), with its baselines, and the statistics every table reports.

pub mod bundle;
pub mod epic;
pub mod kitchen;
pub mod run;
pub mod speed;
pub mod spoken;
pub mod tasks;

use std::collections::BTreeSet;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::data::{Clip, DataError};
use crate::fsutil::{self, AtomicOptions};
use crate::metrics::Scores;
use crate::model::checkpoint;
use crate::model::data::ExampleError;
use crate::model::train::TrainError;

/// A benchmark that could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Examples(#[from] ExampleError),
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Checkpoint(#[from] checkpoint::CheckpointError),
    #[error(transparent)]
    File(#[from] fsutil::FileError),
    #[error("the model: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("{0}")]
    Invalid(String),
}

/// How the text-branch benchmarks (`epic`, `spoken`) train a model: the action decoder alone,
/// the best epoch on the validation clips kept.
#[derive(Debug, Clone, Copy)]
pub struct TextTraining {
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub schedule: crate::model::train::LrSchedule,
    pub progress: bool,
}

impl TextTraining {
    /// Builds `fresh` from the training clips and trains it into `dir`; its epochs' records.
    pub fn train(
        &self,
        fresh: crate::model::train::FreshModel,
        vocab: &crate::steps::Vocabulary,
        (train_set, train_path): (&[crate::model::data::Example], &std::path::Path),
        val_set: &[crate::model::data::Example],
        dir: &std::path::Path,
    ) -> Result<Vec<crate::model::epoch::EpochLog>, BenchError> {
        use crate::model::train::{Mode, TrainOptions, train};
        let seed = fresh.seed;
        let mut model = fresh.build(vocab, train_set, train_path, &candle_core::Device::Cpu)?;
        Ok(train(
            &mut model,
            train_set,
            Some(val_set),
            &TrainOptions {
                mode: Mode::Baseline,
                epochs: self.epochs,
                batch_size: self.batch_size,
                lr: self.lr,
                schedule: self.schedule,
                seed,
                drop: std::collections::HashSet::new(),
                out: dir.to_path_buf(),
                progress: self.progress,
                control: None,
            },
        )?)
    }
}

/// Clips split by video, so no video of the test set was seen in training.
#[derive(Debug, Clone, Default)]
pub struct VideoSplit {
    pub train: Vec<Clip>,
    pub val: Vec<Clip>,
    pub test: Vec<Clip>,
}

/// Splits clips by video: the video ids in a seeded shuffle, the first `test_fraction` to the
/// test set, the next `val_fraction` to validation, the rest to training. Each clip's `split`
/// is set to `train`, `val` or `test`.
pub fn split_by_video(
    clips: Vec<Clip>,
    val_fraction: f64,
    test_fraction: f64,
    seed: u64,
) -> VideoSplit {
    let mut videos: Vec<String> = clips
        .iter()
        .map(|c| c.video_id.clone())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    videos.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let n = videos.len() as f64;
    let n_test = (n * test_fraction).round() as usize;
    let n_val = (n * val_fraction).round() as usize;
    let test: BTreeSet<&str> = videos.iter().take(n_test).map(String::as_str).collect();
    let val: BTreeSet<&str> = (videos.iter().skip(n_test).take(n_val))
        .map(String::as_str)
        .collect();
    let mut split = VideoSplit::default();
    for mut clip in clips {
        let (name, part) = if test.contains(clip.video_id.as_str()) {
            ("test", &mut split.test)
        } else if val.contains(clip.video_id.as_str()) {
            ("val", &mut split.val)
        } else {
            ("train", &mut split.train)
        };
        clip.split = Some(name.into());
        part.push(clip);
    }
    split
}

/// The mean and the sample standard deviation (0 for a single value) of values.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = if values.len() > 1 {
        values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// Writes a benchmark's results as `out/json_name` (pretty JSON) and `out/md_name`.
pub fn write_report<T: Serialize>(
    out: &std::path::Path,
    json_name: &str,
    md_name: &str,
    results: &T,
    markdown: &str,
) -> Result<(), BenchError> {
    let json =
        serde_json::to_string_pretty(results).map_err(|e| BenchError::Invalid(e.to_string()))?;
    fsutil::write_atomic(
        &out.join(json_name),
        json.as_bytes(),
        AtomicOptions::default(),
    )?;
    fsutil::write_atomic(
        &out.join(md_name),
        markdown.as_bytes(),
        AtomicOptions::default(),
    )?;
    Ok(())
}

/// Mean and sample standard deviation of each metric over runs (seeds or folds).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScoreStats {
    pub mean: Scores,
    pub std: Scores,
    pub runs: usize,
}

impl ScoreStats {
    /// `None` when there are no runs.
    pub fn of(runs: &[Scores]) -> Option<Self> {
        let first = runs.first()?;
        let stat = |f: fn(&Scores) -> f64| mean_std(&runs.iter().map(f).collect::<Vec<_>>());
        let (bleu1, bleu1_sd) = stat(|s| s.bleu1);
        let (bleu2, bleu2_sd) = stat(|s| s.bleu2);
        let (meteor, meteor_sd) = stat(|s| s.meteor);
        let (wer, wer_sd) = stat(|s| s.wer);
        let (action_error, action_error_sd) = stat(|s| s.action_error);
        let (task_success, task_success_sd) = stat(|s| s.task_success);
        Some(Self {
            mean: Scores {
                bleu1,
                bleu2,
                meteor,
                wer,
                action_error,
                task_success,
                n: first.n,
            },
            std: Scores {
                bleu1: bleu1_sd,
                bleu2: bleu2_sd,
                meteor: meteor_sd,
                wer: wer_sd,
                action_error: action_error_sd,
                task_success: task_success_sd,
                n: first.n,
            },
            runs: runs.len(),
        })
    }
}

/// One row of a results table: `| name | BLEU-1 | BLEU-2 | METEOR | action error | task success |`,
/// each `mean ± std` (the std left out for a single deterministic run).
pub fn table_row(name: &str, stats: &ScoreStats) -> String {
    let cell = |m: f64, s: f64| {
        if stats.runs > 1 {
            format!("{m:.3} ± {s:.3}")
        } else {
            format!("{m:.3}")
        }
    };
    let (m, s) = (&stats.mean, &stats.std);
    format!(
        "| {name} | {} | {} | {} | {} | {} |",
        cell(m.bleu1, s.bleu1),
        cell(m.bleu2, s.bleu2),
        cell(m.meteor, s.meteor),
        cell(m.action_error, s.action_error),
        cell(m.task_success, s.task_success),
    )
}

/// The header of `table_row`'s tables.
pub const TABLE_HEAD: &str =
    "| | BLEU-1 | BLEU-2 | METEOR | action error | task success |\n|---|---|---|---|---|---|";

/// How many in-house folds kitchen-bench cross-validates over.
pub const KITCHEN_FOLDS: usize = 3;

/// kitchen-bench's clips, loaded from `ego.jsonl`, `web.jsonl` and `inhouse.jsonl` in `data`,
/// with the in-house videos dealt into [`KITCHEN_FOLDS`] folds: sorted by id, shuffled with
/// seed 0, every third. `sous bench run` tests on fold f, validates on f + 1 and trains on
/// f + 2; the bundled model holds fold 0 out the same way.
pub struct KitchenClips {
    pub ego: Vec<crate::model::data::Example>,
    pub web: Vec<crate::model::data::Example>,
    pub folds: Vec<Vec<crate::model::data::Example>>,
}

impl KitchenClips {
    pub fn load(
        data: &std::path::Path,
        vocab: &crate::steps::Vocabulary,
    ) -> Result<Self, BenchError> {
        let actions = crate::model::vocab::ActionVocab::from_vocabulary(vocab);
        let load = |name: &str| {
            crate::model::data::load_examples(&data.join(format!("{name}.jsonl")), vocab, &actions)
        };
        let ego = load("ego")?;
        let web = load("web")?;
        let mut inhouse = load("inhouse")?;
        inhouse.sort_by(|a, b| a.id.cmp(&b.id));
        inhouse.shuffle(&mut ChaCha8Rng::seed_from_u64(0));
        let folds = (0..KITCHEN_FOLDS)
            .map(|f| {
                inhouse
                    .iter()
                    .skip(f)
                    .step_by(KITCHEN_FOLDS)
                    .cloned()
                    .collect()
            })
            .collect();
        Ok(Self { ego, web, folds })
    }

    /// How many in-house clips there are.
    pub fn inhouse_len(&self) -> usize {
        self.folds.iter().map(Vec::len).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clip(video: &str, i: usize) -> Clip {
        Clip {
            id: format!("{video}_{i}"),
            video_id: video.into(),
            start_secs: 0.0,
            end_secs: 1.0,
            features: None,
            subtitle: None,
            actions: None,
            caption: None,
            split: None,
            domain: "epic".into(),
        }
    }

    #[test]
    fn splits_keep_each_video_in_one_part() {
        let clips: Vec<Clip> = (0..20)
            .flat_map(|v| (0..3).map(move |i| clip(&format!("P{v:02}"), i)))
            .collect();
        let split = split_by_video(clips.clone(), 0.1, 0.2, 7);
        assert_eq!(split.test.len(), 4 * 3);
        assert_eq!(split.val.len(), 2 * 3);
        assert_eq!(split.train.len(), 14 * 3);
        let videos = |c: &[Clip]| {
            c.iter()
                .map(|c| c.video_id.clone())
                .collect::<BTreeSet<_>>()
        };
        assert!(videos(&split.test).is_disjoint(&videos(&split.train)));
        assert!(videos(&split.val).is_disjoint(&videos(&split.train)));
        assert!(
            split
                .test
                .iter()
                .all(|c| c.split.as_deref() == Some("test"))
        );
        let again = split_by_video(clips, 0.1, 0.2, 7);
        assert_eq!(
            videos(&again.test),
            videos(&split.test),
            "the split is seeded"
        );
    }

    #[test]
    fn statistics_are_the_mean_and_sample_deviation() {
        let s = |m: f64| Scores {
            bleu1: m,
            bleu2: m,
            meteor: m,
            wer: m,
            action_error: m,
            task_success: m,
            n: 10,
        };
        let stats = ScoreStats::of(&[s(0.2), s(0.4), s(0.6)]).unwrap();
        assert!((stats.mean.meteor - 0.4).abs() < 1e-12);
        assert!((stats.std.meteor - 0.2).abs() < 1e-12);
        assert_eq!(stats.runs, 3);
        assert!(ScoreStats::of(&[]).is_none());
        assert_eq!(
            table_row("x", &stats),
            "| x | 0.400 ± 0.200 | 0.400 ± 0.200 | 0.400 ± 0.200 | 0.400 ± 0.200 | 0.400 ± 0.200 |"
        );
    }
}
