//! Generated action-sequence corpora: references from vocabulary keys, hypotheses made from
//! them by substituting verbs and nouns, deleting, inserting and reordering steps.

use rand::Rng;
use rand::seq::IndexedRandom;

/// How hypotheses differ from their references.
#[derive(Debug, Clone, Copy)]
pub struct Noise {
    pub substitute: f64,
    pub delete: f64,
    pub insert: f64,
    pub swap: f64,
}

impl Noise {
    pub fn uniform(p: f64) -> Self {
        Self {
            substitute: p,
            delete: p / 2.0,
            insert: p / 2.0,
            swap: p / 2.0,
        }
    }
}

fn random_step<R: Rng>(rng: &mut R, verbs: &[String], nouns: &[String]) -> Vec<String> {
    let mut step = vec![verbs.choose(rng).unwrap().clone()];
    let n = if rng.random_bool(0.3) { 2 } else { 1 };
    for _ in 0..n {
        step.push(nouns.choose(rng).unwrap().clone());
    }
    step
}

fn perturb<R: Rng>(
    rng: &mut R,
    steps: &[Vec<String>],
    noise: Noise,
    verbs: &[String],
    nouns: &[String],
) -> Vec<Vec<String>> {
    let mut out: Vec<Vec<String>> = Vec::new();
    for step in steps {
        if rng.random_bool(noise.delete) {
            continue;
        }
        let mut step = step.clone();
        if rng.random_bool(noise.substitute) {
            step[0] = verbs.choose(rng).unwrap().clone();
        }
        for word in step.iter_mut().skip(1) {
            if rng.random_bool(noise.substitute) {
                *word = nouns.choose(rng).unwrap().clone();
            }
        }
        out.push(step);
        if rng.random_bool(noise.insert) {
            out.push(random_step(rng, verbs, nouns));
        }
    }
    for i in 0..out.len().saturating_sub(1) {
        if rng.random_bool(noise.swap) {
            out.swap(i, i + 1);
        }
    }
    if out.is_empty() {
        out.push(random_step(rng, verbs, nouns));
    }
    out
}

fn line(steps: &[Vec<String>]) -> String {
    steps
        .iter()
        .map(|s| s.join(" "))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `lines` hypotheses, each with `refs` references (the first is the one perturbed; the
/// others are light variations of it).
pub fn corpus<R: Rng>(
    rng: &mut R,
    verbs: &[String],
    nouns: &[String],
    lines: usize,
    refs: usize,
    noise: Noise,
) -> (Vec<String>, Vec<Vec<String>>) {
    let mut hyps = Vec::with_capacity(lines);
    let mut all_refs = Vec::with_capacity(lines);
    for _ in 0..lines {
        let len = rng.random_range(2..=7);
        let base: Vec<Vec<String>> = (0..len).map(|_| random_step(rng, verbs, nouns)).collect();
        let mut line_refs = vec![line(&base)];
        for _ in 1..refs {
            line_refs.push(line(&perturb(
                rng,
                &base,
                Noise::uniform(0.1),
                verbs,
                nouns,
            )));
        }
        hyps.push(line(&perturb(rng, &base, noise, verbs, nouns)));
        all_refs.push(line_refs);
    }
    (hyps, all_refs)
}
