//! METEOR placeholder API (replaced below by the full scorer).
use std::ops::AddAssign;

#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeteorStats {
    pub matches: f64,
    pub test_len: f64,
    pub ref_len: f64,
}
impl AddAssign for MeteorStats {
    fn add_assign(&mut self, o: Self) {
        self.matches += o.matches;
        self.test_len += o.test_len;
        self.ref_len += o.ref_len;
    }
}
pub struct Meteor;
impl Meteor {
    pub fn english() -> Self {
        Meteor
    }
    pub fn best_stats(&self, hyp: &str, refs: &[&str]) -> MeteorStats {
        let h: Vec<&str> = hyp.split_whitespace().collect();
        let r: Vec<&str> = refs[0].split_whitespace().collect();
        let m = h.iter().filter(|w| r.contains(w)).count() as f64;
        MeteorStats {
            matches: m,
            test_len: h.len() as f64,
            ref_len: r.len() as f64,
        }
    }
    pub fn score(&self, s: &MeteorStats) -> f64 {
        if s.matches == 0.0 {
            0.0
        } else {
            let p = s.matches / s.test_len;
            let r = s.matches / s.ref_len;
            p * r / (0.85 * p + 0.15 * r)
        }
    }
}
