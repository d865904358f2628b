//! 95 % intervals by resampling whole videos: the clips of one video are not independent,
//! so a resample draws videos (with all their clips), not clips.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Resamples of whole videos for the intervals.
const DRAWS: usize = 1000;

/// A value with its 95 % interval.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Interval {
    pub value: f64,
    pub low: f64,
    pub high: f64,
}

impl std::fmt::Display for Interval {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.3} [{:.3}, {:.3}]", self.value, self.low, self.high)
    }
}

/// The mean of per-clip values, with the 2.5th and 97.5th percentiles of the means over
/// resamples of whole videos (each clip's `(video, value)`).
pub fn video_interval(items: &[(String, f64)], seed: u64) -> Interval {
    let items: Vec<(String, f64, f64)> = items.iter().map(|(v, x)| (v.clone(), *x, 1.0)).collect();
    ratio_interval(&items, seed)
}

/// A ratio of sums, `sum(numerator) / sum(denominator)` over items `(video, numerator,
/// denominator)` (precision: wrong steps flagged over steps flagged), with its interval over
/// resamples of whole videos. 0 where the denominator sums to 0.
pub fn ratio_interval(items: &[(String, f64, f64)], seed: u64) -> Interval {
    let mut by_video: BTreeMap<&str, (f64, f64)> = BTreeMap::new();
    for (v, x, n) in items {
        let e = by_video.entry(v.as_str()).or_default();
        e.0 += x;
        e.1 += n;
    }
    let videos: Vec<(f64, f64)> = by_video.into_values().collect();
    let ratio = |draw: &mut dyn Iterator<Item = (f64, f64)>| {
        let (s, n) = draw.fold((0.0, 0.0), |(s, n), (x, k)| (s + x, n + k));
        if n == 0.0 { 0.0 } else { s / n }
    };
    let value = ratio(&mut videos.iter().copied());
    if videos.is_empty() {
        return Interval {
            value,
            low: value,
            high: value,
        };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut draws: Vec<f64> = (0..DRAWS)
        .map(|_| {
            let picks: Vec<usize> = (0..videos.len())
                .map(|_| rng.random_range(0..videos.len()))
                .collect();
            ratio(&mut picks.iter().map(|&i| videos[i]))
        })
        .collect();
    draws.sort_by(f64::total_cmp);
    Interval {
        value,
        low: draws[(DRAWS as f64 * 0.025) as usize],
        high: draws[(DRAWS as f64 * 0.975) as usize - 1],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_resample_whole_videos() {
        // Two videos: one all right, one all wrong; the interval spans both.
        let items: Vec<(String, f64)> = (0..10)
            .map(|i| (if i < 5 { "a" } else { "b" }.to_string(), f64::from(i < 5)))
            .collect();
        let iv = video_interval(&items, 0);
        assert_eq!(iv.value, 0.5);
        assert!(iv.low <= 0.0 + 1e-9 && iv.high >= 1.0 - 1e-9, "{iv}");
        // 100 videos of 4 clips, three in four videos all right: about 0.75 +- 0.085.
        let items: Vec<(String, f64)> = (0..400)
            .map(|i| (format!("v{}", i / 4), f64::from((i / 4) % 4 != 0)))
            .collect();
        let iv = video_interval(&items, 0);
        assert_eq!(iv.value, 0.75);
        assert!(
            iv.low > 0.6 && iv.low < 0.7 && iv.high > 0.8 && iv.high < 0.9,
            "{iv}"
        );
        // The same clips, each video half right: no spread between videos.
        let items: Vec<(String, f64)> = (0..400)
            .map(|i| (format!("v{}", i / 4), f64::from(i % 2 == 0)))
            .collect();
        let even = video_interval(&items, 0);
        assert_eq!((even.low, even.value, even.high), (0.5, 0.5, 0.5));
    }

    #[test]
    fn a_ratio_is_of_sums_and_resamples_videos() {
        // Video a: 1 of 1; video b: 1 of 3. Pooled 2/4, not the mean of 1 and 1/3.
        let items = vec![
            ("a".to_string(), 1.0, 1.0),
            ("b".to_string(), 1.0, 1.0),
            ("b".to_string(), 0.0, 2.0),
        ];
        let iv = ratio_interval(&items, 3);
        assert_eq!(iv.value, 0.5);
        assert!(iv.low <= 1.0 / 3.0 + 1e-9 && iv.high >= 1.0 - 1e-9, "{iv}");
        // Nothing in the denominator: 0, not NaN.
        assert_eq!(ratio_interval(&[("a".into(), 0.0, 0.0)], 0).value, 0.0);
    }
}
