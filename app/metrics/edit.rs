//! Edit distance over symbol sequences: word error rate (a symbol is a token) and action
//! error rate (a symbol is a whole step).

/// Levenshtein distance between two sequences (substitution, insertion, deletion cost 1).
pub fn edit_distance<T: PartialEq>(hyp: &[T], reference: &[T]) -> usize {
    let mut prev: Vec<usize> = (0..=reference.len()).collect();
    let mut cur = vec![0; reference.len() + 1];
    for (i, h) in hyp.iter().enumerate() {
        cur[0] = i + 1;
        for (j, r) in reference.iter().enumerate() {
            let sub = prev[j] + usize::from(h != r);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[reference.len()]
}

/// For each symbol of `hyp`, whether an alignment with the fewest edits keeps it as a
/// match of `reference` (neither substituted nor inserted): a hypothesis step that is
/// right in its place. Among alignments with the fewest edits, the one with the most
/// matches.
pub fn matched<T: PartialEq>(hyp: &[T], reference: &[T]) -> Vec<bool> {
    let (n, m) = (hyp.len(), reference.len());
    // (edits, -matches) from (i, j) to the end, compared lexicographically.
    let mut cost = vec![vec![(0usize, 0isize); m + 1]; n + 1];
    let skip = |c: (usize, isize)| (c.0 + 1, c.1);
    let pair = |c: (usize, isize), same: bool| if same { (c.0, c.1 - 1) } else { skip(c) };
    for i in (0..=n).rev() {
        for j in (0..=m).rev() {
            cost[i][j] = match (i < n, j < m) {
                (false, false) => (0, 0),
                (true, false) => skip(cost[i + 1][j]),
                (false, true) => skip(cost[i][j + 1]),
                (true, true) => pair(cost[i + 1][j + 1], hyp[i] == reference[j])
                    .min(skip(cost[i + 1][j]))
                    .min(skip(cost[i][j + 1])),
            };
        }
    }
    let mut out = vec![false; n];
    let (mut i, mut j) = (0, 0);
    while i < n && j < m {
        let same = hyp[i] == reference[j];
        if pair(cost[i + 1][j + 1], same) == cost[i][j] {
            out[i] = same;
            i += 1;
            j += 1;
        } else if skip(cost[i + 1][j]) == cost[i][j] {
            i += 1;
        } else {
            j += 1;
        }
    }
    out
}

/// Summed errors over a corpus: for each line, the reference with the fewest edits (ties to
/// the shorter reference) gives the edits and the reference length.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ErrorStats {
    pub edits: usize,
    pub ref_len: usize,
}

impl ErrorStats {
    pub fn add<T: PartialEq>(&mut self, hyp: &[T], refs: &[Vec<T>]) {
        if let Some((edits, len)) = refs.iter().map(|r| (edit_distance(hyp, r), r.len())).min() {
            self.edits += edits;
            self.ref_len += len;
        }
    }

    /// Adds the statistics of another part of the corpus.
    pub fn merge(&mut self, other: &Self) {
        self.edits += other.edits;
        self.ref_len += other.ref_len;
    }

    /// Edits per reference symbol (0 for an empty reference corpus with no edits).
    pub fn rate(&self) -> f64 {
        if self.ref_len == 0 {
            if self.edits == 0 { 0.0 } else { 1.0 }
        } else {
            self.edits as f64 / self.ref_len as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_are_the_steps_kept_in_a_cheapest_alignment() {
        let m = |h: &[&str], r: &[&str]| matched(h, r);
        assert_eq!(m(&["a", "b", "c"], &["a", "b", "c"]), [true, true, true]);
        assert_eq!(m(&["a", "x", "c"], &["a", "b", "c"]), [true, false, true]);
        // An inserted step is not right; the others keep their places.
        assert_eq!(m(&["a", "x", "b"], &["a", "b"]), [true, false, true]);
        // A dropped step costs nothing to the steps written.
        assert_eq!(m(&["a", "c"], &["a", "b", "c"]), [true, true]);
        assert_eq!(
            m(&["b", "a"], &["a", "b"]).iter().filter(|&&x| x).count(),
            1
        );
        assert!(m(&[], &["a"]).is_empty());
        assert_eq!(m(&["a"], &[]), [false]);
    }

    #[test]
    fn distances() {
        fn s(t: &str) -> Vec<&str> {
            t.split(' ').collect()
        }
        assert_eq!(edit_distance(&s("a b c"), &s("a b c")), 0);
        assert_eq!(edit_distance(&s("a x c"), &s("a b c")), 1);
        assert_eq!(edit_distance(&s("a c"), &s("a b c")), 1);
        assert_eq!(edit_distance(&s("a b c d"), &s("a b c")), 1);
        assert_eq!(edit_distance(&s("c b a"), &s("a b c")), 2);
        assert_eq!(edit_distance::<&str>(&[], &s("a b")), 2);
    }

    #[test]
    fn best_reference_per_line() {
        let s = |t: &str| t.split(' ').map(str::to_string).collect::<Vec<_>>();
        let mut stats = ErrorStats::default();
        stats.add(&s("a b"), &[s("x y z w"), s("a b c")]);
        assert_eq!(
            stats,
            ErrorStats {
                edits: 1,
                ref_len: 3
            }
        );
        assert!((stats.rate() - 1.0 / 3.0).abs() < 1e-12);
    }
}
