//! The paper's metrics: BLEU-1 and BLEU-2 (coco-caption), METEOR (METEOR 1.5's scoring),
//! word error rate, action error rate and task success rate.
//!
//! [`score_corpus`] is the library API that `sous metrics`, training and evaluation use.
//! Inputs are raw lines; they are tokenised as coco-caption does ([`tokenize`]).

mod bleu;
pub mod calibration;
mod edit;

mod input;
pub mod interval;
pub mod jar;
pub mod meteor;
mod synonyms;
mod tokenize;

use serde::Serialize;

pub use bleu::BleuStats;
pub use edit::{ErrorStats, edit_distance, matched};
pub use input::{MetricsInputError, read_corpus};
pub use meteor::{Meteor, MeteorModules, MeteorStats};
pub use tokenize::{tokenize, tokenize_line};

/// Corpus scores; every value is a fraction in [0, 1] (error rates may exceed 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Scores {
    pub bleu1: f64,
    pub bleu2: f64,
    pub meteor: f64,
    pub wer: f64,
    pub action_error: f64,
    pub task_success: f64,
    pub n: usize,
}

impl Scores {
    /// The mean of each score over `all` (the clip counts summed); None for no scores.
    pub fn mean(all: &[Scores]) -> Option<Scores> {
        if all.is_empty() {
            return None;
        }
        let n = all.len() as f64;
        let avg = |f: fn(&Scores) -> f64| all.iter().map(f).sum::<f64>() / n;
        Some(Scores {
            bleu1: avg(|s| s.bleu1),
            bleu2: avg(|s| s.bleu2),
            meteor: avg(|s| s.meteor),
            wer: avg(|s| s.wer),
            action_error: avg(|s| s.action_error),
            task_success: avg(|s| s.task_success),
            n: all.iter().map(|s| s.n).sum(),
        })
    }
}

/// Scores of one hypothesis against its references.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SentenceScores {
    pub bleu1: f64,
    pub bleu2: f64,
    pub meteor: f64,
    pub wer: f64,
    pub action_error: f64,
    pub success: bool,
}

/// The steps of a line: comma-separated, each step's tokens joined by single spaces.
pub fn action_steps(line: &str) -> Vec<String> {
    line.split(',')
        .map(tokenize_line)
        .filter(|s| !s.is_empty())
        .collect()
}

/// One hypothesis with its references, prepared once for every metric.
struct Prepared {
    hyp_tokens: String,
    ref_tokens: Vec<String>,
    hyp_steps: Vec<String>,
    ref_steps: Vec<Vec<String>>,
}

impl Prepared {
    fn new(hyp: &str, refs: &[String]) -> Self {
        Self {
            hyp_tokens: tokenize_line(hyp),
            ref_tokens: refs.iter().map(|r| tokenize_line(r)).collect(),
            hyp_steps: action_steps(hyp),
            ref_steps: refs.iter().map(|r| action_steps(r)).collect(),
        }
    }

    fn ref_token_refs(&self) -> Vec<&str> {
        self.ref_tokens.iter().map(String::as_str).collect()
    }

    fn words(&self) -> (Vec<&str>, Vec<Vec<&str>>) {
        (
            self.hyp_tokens.split_whitespace().collect(),
            self.ref_tokens
                .iter()
                .map(|r| r.split_whitespace().collect())
                .collect(),
        )
    }

    fn success(&self) -> bool {
        self.ref_steps.contains(&self.hyp_steps)
    }
}

/// Corpus statistics of every metric, summed line by line.
#[derive(Default)]
struct Totals {
    bleu: BleuStats<2>,
    meteor: MeteorStats,
    words: ErrorStats,
    actions: ErrorStats,
    successes: usize,
    n: usize,
}

impl Totals {
    fn add_line(mut self, meteor: &Meteor, hyp: &str, refs: &[String]) -> Self {
        let p = Prepared::new(hyp, refs);
        self.bleu.add(&p.hyp_tokens, &p.ref_token_refs());
        self.meteor += meteor.best_stats(&p.hyp_tokens, &p.ref_token_refs());
        let (hyp_words, ref_words) = p.words();
        self.words.add(&hyp_words, &ref_words);
        self.actions.add(&p.hyp_steps, &p.ref_steps);
        self.successes += usize::from(p.success());
        self.n += 1;
        self
    }

    /// Every statistic is a sum of whole numbers, so the order of merging does not change it.
    fn merge(mut self, other: Self) -> Self {
        self.bleu.merge(&other.bleu);
        self.meteor.merge(&other.meteor);
        self.words.merge(&other.words);
        self.actions.merge(&other.actions);
        self.successes += other.successes;
        self.n += other.n;
        self
    }
}

/// Scores a corpus: `refs[i]` holds the references of `hyps[i]` (at least one each). Lines
/// are scored in parallel; the result does not depend on the number of threads.
pub fn score_corpus(meteor: &Meteor, hyps: &[String], refs: &[Vec<String>]) -> Scores {
    use rayon::prelude::*;
    let t = hyps
        .par_iter()
        .zip(refs)
        .with_min_len(64)
        .fold(Totals::default, |t, (hyp, refs)| {
            t.add_line(meteor, hyp, refs)
        })
        .reduce(Totals::default, Totals::merge);
    let [bleu1, bleu2] = t.bleu.scores();
    Scores {
        bleu1,
        bleu2,
        meteor: meteor.score(&t.meteor),
        wer: t.words.rate(),
        action_error: t.actions.rate(),
        task_success: if t.n == 0 {
            0.0
        } else {
            t.successes as f64 / t.n as f64
        },
        n: t.n,
    }
}

/// Whether a hypothesis's steps are all right: equal to one reference's steps (a clip's share
/// of [`Scores::task_success`]).
pub fn clip_success(hyp: &str, refs: &[String]) -> bool {
    Prepared::new(hyp, refs).success()
}

/// Scores each hypothesis on its own (BLEU per sentence as coco-caption reports it).
pub fn score_sentences(
    meteor: &Meteor,
    hyps: &[String],
    refs: &[Vec<String>],
) -> Vec<SentenceScores> {
    hyps.iter()
        .zip(refs)
        .map(|(hyp, refs)| {
            let p = Prepared::new(hyp, refs);
            let mut bleu = BleuStats::<2>::default();
            bleu.add(&p.hyp_tokens, &p.ref_token_refs());
            let [bleu1, bleu2] = bleu.scores();
            let (hyp_words, ref_words) = p.words();
            let mut words = ErrorStats::default();
            words.add(&hyp_words, &ref_words);
            let mut actions = ErrorStats::default();
            actions.add(&p.hyp_steps, &p.ref_steps);
            SentenceScores {
                bleu1,
                bleu2,
                meteor: meteor.score(&meteor.best_stats(&p.hyp_tokens, &p.ref_token_refs())),
                wer: words.rate(),
                action_error: actions.rate(),
                success: p.success(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn identical_corpora_score_perfectly() {
        let m = Meteor::english();
        let hyps = s(&["take bowl, pour milk bowl", "turn-on tap, wash celery"]);
        let refs: Vec<Vec<String>> = hyps.iter().map(|h| vec![h.clone()]).collect();
        let scores = score_corpus(&m, &hyps, &refs);
        assert!((scores.bleu1 - 1.0).abs() < 1e-9);
        assert!((scores.bleu2 - 1.0).abs() < 1e-9);
        assert!((scores.meteor - 1.0).abs() < 1e-9, "{}", scores.meteor);
        assert_eq!(
            (
                scores.wer,
                scores.action_error,
                scores.task_success,
                scores.n
            ),
            (0.0, 0.0, 1.0, 2)
        );
    }

    #[test]
    fn parallel_scores_equal_sequential_ones() {
        let m = Meteor::english();
        let hyps: Vec<String> = (0..500)
            .map(|i| {
                format!(
                    "take bowl, pour milk {}, put cup",
                    ["bowl", "cup", "glass"][i % 3]
                )
            })
            .collect();
        let refs: Vec<Vec<String>> = (0..500)
            .map(|i| vec![format!("take {}, pour milk bowl", ["bowl", "cup"][i % 2])])
            .collect();
        let parallel = score_corpus(&m, &hyps, &refs);
        let sequential = hyps
            .iter()
            .zip(&refs)
            .fold(Totals::default(), |t, (h, r)| t.add_line(&m, h, r));
        assert_eq!(parallel.meteor, m.score(&sequential.meteor));
        assert_eq!([parallel.bleu1, parallel.bleu2], sequential.bleu.scores());
        assert_eq!(parallel.wer, sequential.words.rate());
    }

    #[test]
    fn action_error_counts_steps() {
        let m = Meteor::english();
        let hyps = s(&["take bowl, pour milk cup, put bowl"]);
        let refs = vec![s(&["take bowl, pour milk bowl"])];
        let scores = score_corpus(&m, &hyps, &refs);
        // One substituted step and one inserted step over two reference steps.
        assert!((scores.action_error - 1.0).abs() < 1e-12);
        // `take bowl pour milk [cup put] bowl`: two inserted words over five reference words.
        assert!((scores.wer - 2.0 / 5.0).abs() < 1e-12);
        assert_eq!(scores.task_success, 0.0);
        let sentences = score_sentences(&m, &hyps, &refs);
        assert_eq!(sentences.len(), 1);
        assert!(!sentences[0].success);
    }
}
