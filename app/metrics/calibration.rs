//! Whether a model's step probabilities mean what they say: reliability bins, the expected
//! calibration error, and the threshold below which the studio marks a step as unsure,
//! chosen on validation clips (docs/model.md, "Confidence").

use serde::{Deserialize, Serialize};

use super::interval::{Interval, ratio_interval};

/// One generated step: its video (for resampling), the model's probability of it, and
/// whether it is right (kept in a cheapest alignment with the reference steps).
#[derive(Debug, Clone, PartialEq)]
pub struct ScoredStep {
    pub video: String,
    pub confidence: f32,
    pub correct: bool,
}

/// The steps whose confidence falls in `[low, high)` (the last bin includes 1).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bin {
    pub low: f32,
    pub high: f32,
    pub steps: usize,
    pub mean_confidence: f64,
    pub accuracy: f64,
}

/// Reliability of step probabilities over a set of clips.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    pub steps: usize,
    pub accuracy: f64,
    pub mean_confidence: f64,
    /// Expected calibration error: the steps' weighted mean |accuracy - confidence| over
    /// the bins.
    pub ece: f64,
    /// The probability that a right step has a higher confidence than a wrong one.
    pub auroc: f64,
    pub bins: Vec<Bin>,
}

/// Reliability in `bins` equal-width bins.
pub fn calibration(steps: &[ScoredStep], bins: usize) -> Calibration {
    let bins = bins.max(1);
    let mut out: Vec<(usize, f64, usize)> = vec![(0, 0.0, 0); bins];
    for s in steps {
        let b = ((s.confidence.clamp(0.0, 1.0) * bins as f32) as usize).min(bins - 1);
        out[b].0 += 1;
        out[b].1 += f64::from(s.confidence);
        out[b].2 += usize::from(s.correct);
    }
    let n = steps.len().max(1) as f64;
    let ece = out
        .iter()
        .filter(|b| b.0 > 0)
        .map(|&(k, sum, right)| (k as f64 / n) * (right as f64 / k as f64 - sum / k as f64).abs())
        .sum();
    Calibration {
        steps: steps.len(),
        accuracy: steps.iter().filter(|s| s.correct).count() as f64 / n,
        mean_confidence: steps.iter().map(|s| f64::from(s.confidence)).sum::<f64>() / n,
        ece,
        auroc: auroc(steps),
        bins: out
            .iter()
            .enumerate()
            .map(|(i, &(k, sum, right))| Bin {
                low: i as f32 / bins as f32,
                high: (i + 1) as f32 / bins as f32,
                steps: k,
                mean_confidence: if k == 0 { 0.0 } else { sum / k as f64 },
                accuracy: if k == 0 { 0.0 } else { right as f64 / k as f64 },
            })
            .collect(),
    }
}

/// The Mann-Whitney estimate: the share of (right, wrong) pairs the confidence orders
/// right, ties counting half. 0.5 when either kind is missing.
fn auroc(steps: &[ScoredStep]) -> f64 {
    let mut sorted: Vec<&ScoredStep> = steps.iter().collect();
    sorted.sort_by(|a, b| a.confidence.total_cmp(&b.confidence));
    let (mut wrong_below, mut pairs_won) = (0.0f64, 0.0f64);
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i;
        while j < sorted.len() && sorted[j].confidence == sorted[i].confidence {
            j += 1;
        }
        let tie = &sorted[i..j];
        let right = tie.iter().filter(|s| s.correct).count() as f64;
        let wrong = tie.len() as f64 - right;
        pairs_won += right * (wrong_below + wrong / 2.0);
        wrong_below += wrong;
        i = j;
    }
    let right = steps.iter().filter(|s| s.correct).count() as f64;
    let wrong = steps.len() as f64 - right;
    if right == 0.0 || wrong == 0.0 {
        0.5
    } else {
        pairs_won / (right * wrong)
    }
}

/// Marking the steps below a threshold as unsure: how many are marked, how many of the
/// marked are wrong (precision), how many of the wrong are marked (recall).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Flagging {
    pub threshold: f32,
    pub flagged: Interval,
    pub precision: Interval,
    pub recall: Interval,
    pub f1: f64,
}

/// The thresholds tried: 0.05 to 0.95 in steps of 0.05.
pub fn thresholds() -> impl Iterator<Item = f32> {
    (1..20).map(|i| i as f32 * 0.05)
}

/// Precision, recall and the share marked at `threshold`, with 95 % intervals over
/// resampled videos.
pub fn flagging(steps: &[ScoredStep], threshold: f32, seed: u64) -> Flagging {
    let flag = |s: &ScoredStep| s.confidence < threshold;
    let items = |num: &dyn Fn(&ScoredStep) -> bool, den: &dyn Fn(&ScoredStep) -> bool| {
        steps
            .iter()
            .map(|s| {
                (
                    s.video.clone(),
                    f64::from(u8::from(num(s))),
                    f64::from(u8::from(den(s))),
                )
            })
            .collect::<Vec<_>>()
    };
    let precision = ratio_interval(&items(&|s| flag(s) && !s.correct, &flag), seed);
    let recall = ratio_interval(&items(&|s| flag(s) && !s.correct, &|s| !s.correct), seed);
    let flagged = ratio_interval(&items(&flag, &|_| true), seed);
    let f1 = if precision.value + recall.value > 0.0 {
        2.0 * precision.value * recall.value / (precision.value + recall.value)
    } else {
        0.0
    };
    Flagging {
        threshold,
        flagged,
        precision,
        recall,
        f1,
    }
}

/// The threshold of [`thresholds`] whose marks find the wrong steps best (the highest F1 of
/// precision and recall; ties to the lower threshold, which marks fewer). `None` without
/// a wrong step to find.
pub fn choose_threshold(steps: &[ScoredStep]) -> Option<f32> {
    if steps.iter().all(|s| s.correct) {
        return None;
    }
    let mut best: Option<(f64, f32)> = None;
    for t in thresholds() {
        let f1 = flagging_f1(steps, t);
        if best.is_none_or(|(b, _)| f1 > b) {
            best = Some((f1, t));
        }
    }
    best.map(|(_, t)| t)
}

/// F1 of marking the wrong steps at `t` (without the intervals).
fn flagging_f1(steps: &[ScoredStep], t: f32) -> f64 {
    let flagged = steps.iter().filter(|s| s.confidence < t).count() as f64;
    let wrong = steps.iter().filter(|s| !s.correct).count() as f64;
    let hit = steps
        .iter()
        .filter(|s| s.confidence < t && !s.correct)
        .count() as f64;
    if hit == 0.0 {
        0.0
    } else {
        2.0 * hit / (flagged + wrong)
    }
}

/// The threshold kept beside a model (`confidence.json` in its folder): steps below it are
/// marked as unsure in the studio.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfidenceThreshold {
    pub format: String,
    /// Steps with a lower probability are marked.
    pub unsure_below: f32,
    /// The clips it was chosen on (a validation manifest).
    pub chosen_on: String,
    /// Steps of those clips, and what marking did on them.
    pub steps: usize,
    pub precision: f64,
    pub recall: f64,
}

/// The `format` of `confidence.json`.
pub const THRESHOLD_FORMAT: &str = "sous.confidence/1";

#[cfg(test)]
mod tests {
    use super::*;

    fn step(video: &str, confidence: f32, correct: bool) -> ScoredStep {
        ScoredStep {
            video: video.into(),
            confidence,
            correct,
        }
    }

    #[test]
    fn calibrated_probabilities_have_no_calibration_error() {
        // In the 0.8 bin, 4 of 5 right; in the 0.2 bin 1 of 5.
        let mut steps = Vec::new();
        for i in 0..5 {
            steps.push(step("a", 0.8, i < 4));
            steps.push(step("b", 0.2, i < 1));
        }
        let c = calibration(&steps, 10);
        assert!(c.ece < 1e-6, "{c:?}");
        assert_eq!(c.steps, 10);
        assert!((c.accuracy - 0.5).abs() < 1e-9);
        assert_eq!(c.bins[8].steps, 5);
        assert!((c.bins[8].accuracy - 0.8).abs() < 1e-9);
        // Overconfident: everything at 0.9 and half right.
        let over: Vec<ScoredStep> = (0..10).map(|i| step("a", 0.9, i % 2 == 0)).collect();
        assert!((calibration(&over, 10).ece - 0.4).abs() < 1e-6);
        // A confidence of exactly 1 is in the last bin.
        assert_eq!(calibration(&[step("a", 1.0, true)], 10).bins[9].steps, 1);
    }

    #[test]
    fn auroc_orders_right_above_wrong() {
        let separated = [step("a", 0.9, true), step("a", 0.1, false)];
        assert_eq!(auroc(&separated), 1.0);
        let reversed = [step("a", 0.1, true), step("a", 0.9, false)];
        assert_eq!(auroc(&reversed), 0.0);
        let tied = [step("a", 0.5, true), step("a", 0.5, false)];
        assert_eq!(auroc(&tied), 0.5);
        assert_eq!(auroc(&[step("a", 0.5, true)]), 0.5);
    }

    #[test]
    fn the_threshold_chosen_finds_the_wrong_steps() {
        // Wrong steps below 0.3, right ones above 0.6: any threshold in (0.3, 0.6] marks
        // exactly the wrong ones; the lowest is chosen.
        let mut steps = Vec::new();
        for (i, c) in [0.1, 0.2, 0.25, 0.65, 0.7, 0.9, 0.95].iter().enumerate() {
            steps.push(step(&format!("v{i}"), *c, *c > 0.5));
        }
        let t = choose_threshold(&steps).unwrap();
        assert!((t - 0.3).abs() < 1e-6, "{t}");
        let f = flagging(&steps, t, 0);
        assert_eq!((f.precision.value, f.recall.value, f.f1), (1.0, 1.0, 1.0));
        assert!((f.flagged.value - 3.0 / 7.0).abs() < 1e-9);
        // Nothing wrong: nothing to choose.
        assert_eq!(choose_threshold(&[step("a", 0.4, true)]), None);
    }
}
