//! Corpus BLEU as coco-caption's `bleu_scorer.py` computes it: clipped n-gram counts summed
//! over the corpus, the closest reference length (ties to the shorter), brevity penalty
//! exp(1 - r/c), and its smoothing constants.

use rustc_hash::FxHashMap;

const SMALL: f64 = 1e-9;
const TINY: f64 = 1e-15;

/// Summed BLEU statistics of a corpus, up to n-grams of order `N`.
#[derive(Debug, Clone, PartialEq)]
pub struct BleuStats<const N: usize> {
    pub test_len: usize,
    pub ref_len: usize,
    pub guess: [usize; N],
    pub correct: [usize; N],
}

impl<const N: usize> Default for BleuStats<N> {
    fn default() -> Self {
        Self {
            test_len: 0,
            ref_len: 0,
            guess: [0; N],
            correct: [0; N],
        }
    }
}

impl<const N: usize> BleuStats<N> {
    /// Adds one hypothesis with its references (all already tokenised, space-separated).
    pub fn add(&mut self, hyp: &str, refs: &[&str]) {
        let hyp_words: Vec<&str> = hyp.split_whitespace().collect();
        let mut max_ref_counts: FxHashMap<&[&str], usize> = FxHashMap::default();
        let ref_words: Vec<Vec<&str>> = refs
            .iter()
            .map(|r| r.split_whitespace().collect())
            .collect();
        let ref_lens: Vec<usize> = ref_words.iter().map(Vec::len).collect();
        for words in &ref_words {
            for (gram, count) in counts(words, N) {
                let entry = max_ref_counts.entry(gram).or_default();
                *entry = (*entry).max(count);
            }
        }
        let test_len = hyp_words.len();
        // Closest reference length; on a tie the shorter one.
        let ref_len = ref_lens
            .iter()
            .map(|&l| (l.abs_diff(test_len), l))
            .min()
            .map_or(0, |(_, l)| l);
        self.test_len += test_len;
        self.ref_len += ref_len;
        for k in 0..N {
            self.guess[k] += (test_len + 1).saturating_sub(k + 1);
        }
        for (gram, count) in counts(&hyp_words, N) {
            let clipped = count.min(max_ref_counts.get(&gram).copied().unwrap_or(0));
            self.correct[gram.len() - 1] += clipped;
        }
    }

    /// Adds the statistics of another part of the corpus.
    pub fn merge(&mut self, other: &Self) {
        self.test_len += other.test_len;
        self.ref_len += other.ref_len;
        for k in 0..N {
            self.guess[k] += other.guess[k];
            self.correct[k] += other.correct[k];
        }
    }

    /// Cumulative BLEU-1 .. BLEU-N.
    pub fn scores(&self) -> [f64; N] {
        let mut out = [0.0; N];
        let mut product = 1.0;
        for (k, score) in out.iter_mut().enumerate() {
            product *= (self.correct[k] as f64 + TINY) / (self.guess[k] as f64 + SMALL);
            *score = product.powf(1.0 / (k as f64 + 1.0));
        }
        let ratio = (self.test_len as f64 + TINY) / (self.ref_len as f64 + SMALL);
        if ratio < 1.0 {
            let bp = (1.0 - 1.0 / ratio).exp();
            for v in &mut out {
                *v *= bp;
            }
        }
        out
    }
}

/// The n-grams of orders 1..=n with their counts; keys borrow from `words`.
fn counts<'w, 'a>(words: &'w [&'a str], n: usize) -> FxHashMap<&'w [&'a str], usize> {
    let mut map = FxHashMap::with_capacity_and_hasher(words.len() * n, Default::default());
    for k in 1..=n {
        for gram in words.windows(k) {
            *map.entry(gram).or_default() += 1;
        }
    }
    map
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_and_disjoint_corpora() {
        let mut s = BleuStats::<2>::default();
        s.add("take bowl pour milk bowl", &["take bowl pour milk bowl"]);
        let [b1, b2] = s.scores();
        assert!((b1 - 1.0).abs() < 1e-9 && (b2 - 1.0).abs() < 1e-9);
        let mut s = BleuStats::<2>::default();
        s.add("wash plate", &["take bowl"]);
        assert!(s.scores()[0] < 1e-6);
    }

    #[test]
    fn clipping_closest_length_and_brevity_penalty() {
        // hyp "the the the" vs ref "the cat": unigram precision clipped to 1/3.
        let mut s = BleuStats::<2>::default();
        s.add("the the the", &["the cat", "a cat sat on it"]);
        assert_eq!(s.correct, [1, 0]);
        assert_eq!(s.guess, [3, 2]);
        // |3-2| = 1 = |3-4|? lengths 2 and 5: closest is 2.
        assert_eq!(s.ref_len, 2);
        let mut s = BleuStats::<1>::default();
        s.add("take bowl", &["take bowl pour milk"]);
        let expected = (1.0 - 4.0 / 2.0f64).exp();
        assert!((s.scores()[0] - expected).abs() < 1e-9);
        // Ties go to the shorter reference.
        let mut s = BleuStats::<1>::default();
        s.add("a b c", &["a b c d", "a b"]);
        assert_eq!(s.ref_len, 2);
    }
}
