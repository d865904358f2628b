//! `sous bench run`: the paper's experiments on kitchen-bench (`sous bench-data generate`).
//!
//! The in-house videos are cut into 3 folds by video; for fold f the test set is fold f, the
//! validation set fold f+1 and fold f+2 joins the training data. Per seed and fold:
//! - the baseline (actions only: ego + in-house training fold),
//! - multi-task (+ the web captions as the auxiliary task),
//! - weak supervision on top: the semantic classifier trained on the in-house training
//!   fold, then fine-tuning with L_mt + L_weak,
//!
//! each scored on the test fold without and with task knowledge; the proposed (weak) model
//! also with streams dropped at test time (and, in the full run, at training time too), with
//! subtitles corrupted to the paper's ASR word error rate, by simulating its plans, and its
//! caption decoder on held-out web videos. Numbers are means over the folds, then mean ± std
//! over the seeds.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use candle_core::Device;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{
    BenchError, KITCHEN_FOLDS, KitchenClips, ScoreStats, TABLE_HEAD, mean_std, table_row,
    write_report,
};
use crate::metrics::{Meteor, Scores, score_corpus};
use crate::model::data::{Example, Modality};
use crate::model::lesson_gen::task_knowledge;
use crate::model::train::{
    FreshModel, LrSchedule, Mode, TrainOptions, evaluate, train, train_classifier,
};
use crate::model::vocab::ActionVocab;
use crate::model::{DecodeOptions, Model, ModelConfig, checkpoint};
use crate::motion::planner::PlanOptions;
use crate::motion::skills::SkillLibrary;
use crate::motion::workbench::Workbench;
use crate::scene::Scene;
use crate::sim::{SimOptions, simulate};
use crate::steps::Vocabulary;

/// The word error rate of the paper's speech recogniser on its test speech.
pub const PAPER_ASR_WER: f64 = 0.309;

/// What to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// A `sous bench-data generate` folder.
    pub data: PathBuf,
    pub out: PathBuf,
    pub seeds: Vec<u64>,
    pub config: ModelConfig,
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    /// Also train with each stream left out (the train-and-test rows of Table 2).
    pub train_ablations: bool,
    /// Simulate the generated plans (task success by the simulator).
    pub simulate: bool,
    /// Reuse the models an earlier run into the same folder trained to the end (see
    /// [`finished`]); the rest are trained.
    pub resume: bool,
    pub progress: bool,
}

/// Whether `dir` holds a model trained to the end: its checkpoint, and a `train.jsonl` whose
/// last record is epoch `epochs` (a run stopped during training left fewer).
pub fn finished(dir: &Path, epochs: usize) -> bool {
    if !dir.join("model.safetensors").is_file() {
        return false;
    }
    let Ok(text) = crate::fsutil::read_text(&dir.join("train.jsonl"), crate::limits::DATA) else {
        return false;
    };
    text.lines().count() == epochs
        && text
            .lines()
            .last()
            .and_then(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .and_then(|v| v.get("epoch").and_then(|e| e.as_u64()))
            == Some(epochs as u64)
}

/// One row: its scores per seed (each the mean over the folds) and their statistics.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub name: String,
    pub per_seed: Vec<Scores>,
    pub stats: Option<ScoreStats>,
}

/// A number per seed and its mean and std.
#[derive(Debug, Clone, Serialize)]
pub struct Value {
    pub per_seed: Vec<f64>,
    pub mean: f64,
    pub std: f64,
}

impl Value {
    fn of(per_seed: Vec<f64>) -> Self {
        let (mean, std) = mean_std(&per_seed);
        Self {
            per_seed,
            mean,
            std,
        }
    }
}

/// results.json.
#[derive(Debug, Clone, Serialize)]
pub struct RunResults {
    pub format: &'static str,
    pub data: PathBuf,
    pub seeds: Vec<u64>,
    pub folds: usize,
    pub config: ModelConfig,
    pub epochs: usize,
    pub clips: BTreeMap<String, usize>,
    /// Table 1: the three models, with and without task knowledge.
    pub main: Vec<Row>,
    /// Table 2: streams left out, and the ASR row.
    pub ablations: Vec<Row>,
    /// Table 3: task success by the simulator, without and with task knowledge.
    pub simulated_success: BTreeMap<String, Value>,
    /// The caption decoder's METEOR on held-out web videos.
    pub caption_meteor: Option<Value>,
}

/// Substitutes, deletes and inserts words (seeded) until the word error rate against the
/// original reaches `wer`: a stand-in for a speech recogniser's transcript.
pub fn corrupt_words(text: &str, wer: f64, filler: &[String], rng: &mut impl Rng) -> String {
    let mut out: Vec<String> = Vec::new();
    let pick = |rng: &mut dyn rand::RngCore| -> Option<String> {
        (!filler.is_empty()).then(|| filler[rng.random_range(0..filler.len())].clone())
    };
    for w in text.split_whitespace() {
        if rng.random::<f64>() >= wer {
            out.push(w.to_string());
            continue;
        }
        // A substitution, a deletion or an insertion, one word error each.
        match rng.random_range(0..3) {
            0 => out.extend(pick(rng)),
            1 => {}
            _ => {
                out.push(w.to_string());
                out.extend(pick(rng));
            }
        }
    }
    out.join(" ")
}

fn mean_scores(all: &[Scores]) -> Scores {
    let stats = ScoreStats::of(all).expect("at least one fold");
    stats.mean
}

struct FoldData {
    train_actions: Vec<Example>,
    train_all: Vec<Example>,
    pairs: Vec<Example>,
    val: Vec<Example>,
    test: Vec<Example>,
}

/// Runs the benchmark and writes `out/results.json` and `out/RESULTS.md`.
pub fn run(vocab: &Vocabulary, opts: &RunOptions) -> Result<RunResults, BenchError> {
    if opts.seeds.is_empty() {
        return Err(BenchError::Invalid(
            "at least one training seed is needed".into(),
        ));
    }
    let actions = ActionVocab::from_vocabulary(vocab);
    let KitchenClips { ego, web, folds } = KitchenClips::load(&opts.data, vocab)?;
    const FOLDS: usize = KITCHEN_FOLDS;
    let inhouse_len: usize = folds.iter().map(Vec::len).sum();
    // Two in-house videos a fold at least: the semantic classifier learns from the pairs of one.
    if inhouse_len < 2 * FOLDS || ego.is_empty() || web.len() < 2 {
        return Err(BenchError::Invalid(format!(
            "{}: kitchen-bench needs ego and web videos and at least {} in-house ones (sous bench-data generate --videos 18 or more)",
            opts.data.display(),
            2 * FOLDS
        )));
    }
    // Web videos held out for the caption decoder's score: every fifth (the last of fewer).
    let held = |i: usize| i % 5 == 4 || (web.len() < 5 && i + 1 == web.len());
    let web_test: Vec<Example> = (web.iter().enumerate())
        .filter(|(i, _)| held(*i))
        .map(|(_, e)| e.clone())
        .collect();
    let web_train: Vec<Example> = (web.iter().enumerate())
        .filter(|(i, _)| !held(*i))
        .map(|(_, e)| e.clone())
        .collect();
    let fold_data = |f: usize| FoldData {
        train_actions: ego.iter().chain(&folds[(f + 2) % FOLDS]).cloned().collect(),
        train_all: ego
            .iter()
            .chain(&web_train)
            .chain(&folds[(f + 2) % FOLDS])
            .cloned()
            .collect(),
        pairs: folds[(f + 2) % FOLDS].clone(),
        val: folds[(f + 1) % FOLDS].clone(),
        test: folds[f].clone(),
    };

    let device = Device::Cpu;
    let meteor = Meteor::english();
    let skills = Arc::new(SkillLibrary::bundled().map_err(|e| BenchError::Invalid(e.to_string()))?);
    let shared_vocab = Arc::new(vocab.clone());
    let data_path = opts.data.join("ego.jsonl");
    let none = HashSet::new();
    let plain = DecodeOptions::within(vocab, &actions, None);
    let mut scorer = Scorer::new(vocab, &meteor, &plain, &opts.data);
    let mut sim_cache: HashMap<(String, String), bool> = HashMap::new();
    let scene_path = |id: &str| opts.data.join("scenes").join(format!("{id}.json"));
    let fresh = |seed: u64, name: &str| FreshModel {
        config: opts.config.clone(),
        seed,
        lexicon: true,
        id: format!("{}-kitchen-{name}", opts.config.name),
    };
    let train_opts =
        |mode: Mode, seed: u64, out: PathBuf, epochs: usize, drop: HashSet<Modality>| {
            TrainOptions {
                mode,
                epochs,
                batch_size: opts.batch_size,
                lr: opts.lr,
                schedule: LrSchedule::CONSTANT,
                seed,
                drop,
                out,
                progress: opts.progress,
                control: None,
            }
        };

    let resumed = |dir: &Path, epochs: usize| {
        let done = opts.resume && finished(dir, epochs);
        if done {
            tracing::info!(model = %dir.display(), "reused: trained to the end by an earlier run");
        }
        done
    };

    // A fresh model trained into `dir` (unless a resumed run finished it there), loaded at
    // its best epoch.
    let train_fresh = |seed: u64,
                       name: &str,
                       mode: Mode,
                       set: &[Example],
                       val: &[Example],
                       dir: &Path,
                       drop: HashSet<Modality>|
     -> Result<Model, BenchError> {
        if !resumed(dir, opts.epochs) {
            let mut m = fresh(seed, name).build(vocab, set, &data_path, &device)?;
            let out = dir.to_path_buf();
            train(
                &mut m,
                set,
                Some(val),
                &train_opts(mode, seed, out, opts.epochs, drop),
            )?;
        }
        Ok(checkpoint::load_for(dir, &device, vocab)?)
    };

    // Per row name: the fold means per seed.
    let mut per_row: BTreeMap<String, Vec<Scores>> = BTreeMap::new();
    let mut sim_rows: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut caption_scores = Vec::new();
    for &seed in &opts.seeds {
        let mut fold_rows: BTreeMap<String, Vec<Scores>> = BTreeMap::new();
        let mut fold_sims: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        let mut fold_captions = Vec::new();
        for f in 0..FOLDS {
            let d = fold_data(f);
            let dir = opts.out.join("models").join(format!("seed{seed}-fold{f}"));
            // The three models.
            let base = train_fresh(
                seed,
                "baseline",
                Mode::Baseline,
                &d.train_actions,
                &d.val,
                &dir.join("baseline"),
                none.clone(),
            )?;
            scorer.score(&mut fold_rows, "baseline", &base, &d.test, &none, false)?;
            scorer.score(
                &mut fold_rows,
                "baseline + task knowledge",
                &base,
                &d.test,
                &none,
                true,
            )?;

            let mut mt = train_fresh(
                seed,
                "multitask",
                Mode::Multitask,
                &d.train_all,
                &d.val,
                &dir.join("multitask"),
                none.clone(),
            )?;
            scorer.score(&mut fold_rows, "multi-task", &mt, &d.test, &none, false)?;
            scorer.score(
                &mut fold_rows,
                "multi-task + task knowledge",
                &mt,
                &d.test,
                &none,
                true,
            )?;

            // The caption decoder on held-out web videos.
            let mut hyps = Vec::new();
            let mut refs = Vec::new();
            for e in &web_test {
                let inputs =
                    crate::model::data::batch_inputs(&[e], &mt.config, &mt.vocab, &none, &device)?;
                hyps.push(mt.generate_caption(&inputs)?);
                refs.push(vec![e.caption.clone().unwrap_or_default()]);
            }
            fold_captions.push(score_corpus(&meteor, &hyps, &refs).meteor);

            let weak_dir = dir.join("weak");
            if !resumed(&weak_dir, opts.epochs.div_ceil(2)) {
                train_classifier(
                    &mut mt,
                    &d.pairs,
                    opts.epochs,
                    opts.batch_size,
                    opts.lr,
                    seed,
                )?;
                let mut weak = mt;
                train(
                    &mut weak,
                    &d.train_all,
                    Some(&d.val),
                    &train_opts(
                        Mode::Weak,
                        seed,
                        weak_dir.clone(),
                        opts.epochs.div_ceil(2),
                        none.clone(),
                    ),
                )?;
            }
            let weak = checkpoint::load_for(&weak_dir, &device, vocab)?;
            let generated = scorer.score(
                &mut fold_rows,
                "+ weak supervision",
                &weak,
                &d.test,
                &none,
                false,
            )?;
            let generated_tk = scorer.score(
                &mut fold_rows,
                "+ weak supervision + task knowledge",
                &weak,
                &d.test,
                &none,
                true,
            )?;

            // Streams left out at test time, and the ASR transcript.
            for (name, stream) in [
                ("audio", Modality::Audio),
                ("subtitle", Modality::Subtitle),
                ("video", Modality::Video),
            ] {
                scorer.score(
                    &mut fold_rows,
                    &format!("without {name} (test)"),
                    &weak,
                    &d.test,
                    &HashSet::from([stream]),
                    false,
                )?;
            }
            let filler: Vec<String> = weak
                .vocab
                .subtitles
                .words
                .iter()
                .skip(crate::model::vocab::SPECIALS.len())
                .take(200)
                .cloned()
                .collect();
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
            let asr: Vec<Example> = d
                .test
                .iter()
                .map(|e| Example {
                    subtitle: e
                        .subtitle
                        .as_deref()
                        .map(|s| corrupt_words(s, PAPER_ASR_WER, &filler, &mut rng)),
                    ..e.clone()
                })
                .collect();
            scorer.score(
                &mut fold_rows,
                "subtitles as ASR (30.9 % WER)",
                &weak,
                &asr,
                &none,
                false,
            )?;
            if opts.train_ablations {
                for (name, stream) in [
                    ("audio", Modality::Audio),
                    ("subtitle", Modality::Subtitle),
                    ("video", Modality::Video),
                ] {
                    let drop = HashSet::from([stream]);
                    let without = format!("without-{name}");
                    let m = train_fresh(
                        seed,
                        &without,
                        Mode::Multitask,
                        &d.train_all,
                        &d.val,
                        &dir.join(&without),
                        drop.clone(),
                    )?;
                    scorer.score(
                        &mut fold_rows,
                        &format!("without {name} (train and test, multi-task)"),
                        &m,
                        &d.test,
                        &drop,
                        false,
                    )?;
                }
            }

            // Task success by the simulator: plan the generated steps in each video's scene.
            if opts.simulate {
                for (name, hyps) in [
                    ("without task knowledge", &generated),
                    ("with task knowledge", &generated_tk),
                ] {
                    let mut ok = 0usize;
                    for (e, steps) in d.test.iter().zip(hyps) {
                        let key = (e.id.clone(), steps.clone());
                        let success = match sim_cache.get(&key) {
                            Some(&s) => s,
                            None => {
                                let s = simulate_steps(
                                    &scene_path(&e.id),
                                    &shared_vocab,
                                    &skills,
                                    steps,
                                );
                                sim_cache.insert(key, s);
                                s
                            }
                        };
                        ok += usize::from(success);
                    }
                    fold_sims
                        .entry(name.to_string())
                        .or_default()
                        .push(ok as f64 / d.test.len().max(1) as f64);
                }
            }
            tracing::info!(seed, fold = f, "fold done");
        }
        for (name, scores) in fold_rows {
            per_row.entry(name).or_default().push(mean_scores(&scores));
        }
        for (name, values) in fold_sims {
            sim_rows
                .entry(name)
                .or_default()
                .push(values.iter().sum::<f64>() / values.len().max(1) as f64);
        }
        caption_scores.push(fold_captions.iter().sum::<f64>() / fold_captions.len().max(1) as f64);
    }

    let row = |name: &String| Row {
        name: name.clone(),
        stats: ScoreStats::of(&per_row[name]),
        per_seed: per_row[name].clone(),
    };
    let is_main = |n: &str| {
        n.starts_with("baseline") || n.starts_with("multi-task") || n.starts_with("+ weak")
    };
    let results = RunResults {
        format: "sous.bench.kitchen/1",
        data: opts.data.clone(),
        seeds: opts.seeds.clone(),
        folds: FOLDS,
        config: opts.config.clone(),
        epochs: opts.epochs,
        clips: BTreeMap::from([
            ("ego".to_string(), ego.len()),
            ("web".to_string(), web.len()),
            ("inhouse".to_string(), inhouse_len),
        ]),
        main: scorer
            .order
            .iter()
            .filter(|n| is_main(n))
            .map(row)
            .collect(),
        ablations: scorer
            .order
            .iter()
            .filter(|n| !is_main(n))
            .map(row)
            .collect(),
        simulated_success: sim_rows
            .into_iter()
            .map(|(k, v)| (k, Value::of(v)))
            .collect(),
        caption_meteor: Some(Value::of(caption_scores)),
    };
    write_report(
        &opts.out,
        "results.json",
        "RESULTS.md",
        &results,
        &markdown(&results),
    )?;
    Ok(results)
}

/// Scores models on test clips, per clip with its own scene's task knowledge.
/// Scores models on kitchen-bench clips, with each video's own scene as task knowledge.
pub(super) struct Scorer<'a> {
    vocab: &'a Vocabulary,
    meteor: &'a Meteor,
    plain: &'a DecodeOptions,
    data: &'a Path,
    /// The allowed nouns of each scene file.
    scenes: HashMap<PathBuf, HashSet<usize>>,
    /// Row names in the order first scored.
    order: Vec<String>,
}

impl<'a> Scorer<'a> {
    /// A scorer of the clips of the kitchen-bench folder `data`.
    pub(super) fn new(
        vocab: &'a Vocabulary,
        meteor: &'a Meteor,
        plain: &'a DecodeOptions,
        data: &'a Path,
    ) -> Self {
        Self {
            vocab,
            meteor,
            plain,
            data,
            scenes: HashMap::new(),
            order: Vec::new(),
        }
    }

    /// Scores `model` on `test` as row `name` of this fold; returns the generated steps.
    pub(super) fn score(
        &mut self,
        rows: &mut BTreeMap<String, Vec<Scores>>,
        name: &str,
        model: &Model,
        test: &[Example],
        drop: &HashSet<Modality>,
        knowledge: bool,
    ) -> Result<Vec<String>, BenchError> {
        let mut hyps = Vec::new();
        let mut refs = Vec::new();
        for e in test {
            let opts = if knowledge {
                let path = self.data.join("scenes").join(format!("{}.json", e.id));
                if !self.scenes.contains_key(&path) {
                    let allowed = task_knowledge(&path, self.vocab, &model.vocab.actions)
                        .map_err(|e| BenchError::Invalid(e.to_string()))?;
                    self.scenes.insert(path.clone(), allowed);
                }
                DecodeOptions::within(
                    self.vocab,
                    &model.vocab.actions,
                    self.scenes.get(&path).cloned(),
                )
            } else {
                self.plain.clone()
            };
            let (_, clips) = evaluate(model, std::slice::from_ref(e), drop, &opts, self.meteor)?;
            for r in clips {
                hyps.push(r.hypothesis);
                refs.push(vec![r.reference]);
            }
        }
        if !self.order.iter().any(|o| o == name) {
            self.order.push(name.to_string());
        }
        rows.entry(name.to_string())
            .or_default()
            .push(score_corpus(self.meteor, &hyps, &refs));
        Ok(hyps)
    }
}

/// Plans steps in a scene and simulates them: true when every step and the plan succeed.
pub(super) fn simulate_steps(
    scene_path: &Path,
    vocab: &Arc<Vocabulary>,
    skills: &Arc<SkillLibrary>,
    steps: &str,
) -> bool {
    if steps.trim().is_empty() {
        return false;
    }
    let Ok(scene) = Scene::load(scene_path, vocab) else {
        return false;
    };
    let Ok(wb) = Workbench::new(scene_path, scene, Arc::clone(skills), Arc::clone(vocab)) else {
        return false;
    };
    let Ok(plan) = wb.plan(steps, None, PlanOptions::default()) else {
        return false;
    };
    if !plan.success {
        return false;
    }
    let options = SimOptions {
        hz: 120.0,
        particles: Some(40),
        ..SimOptions::default()
    };
    simulate(&wb.scene, &wb.robot, &plan, None, &options, None)
        .map(|r| r.success && r.steps.iter().all(|s| s.success))
        .unwrap_or(false)
}

/// The tables as Markdown.
pub fn markdown(r: &RunResults) -> String {
    let mut out = format!(
        "# kitchen-bench results\n\n{} ego, {} web and {} in-house videos from {}; {}-fold \
         cross-validation over the in-house videos; every number the mean over the folds, then \
         mean ± std over seeds {:?} (config `{}`, {} epochs).\n\n## Action sequences (Table 1)\n\n{TABLE_HEAD}\n",
        r.clips.get("ego").copied().unwrap_or(0),
        r.clips.get("web").copied().unwrap_or(0),
        r.clips.get("inhouse").copied().unwrap_or(0),
        r.data.display(),
        r.folds,
        r.seeds,
        r.config.name,
        r.epochs,
    );
    for row in &r.main {
        if let Some(s) = &row.stats {
            out.push_str(&table_row(&row.name, s));
            out.push('\n');
        }
    }
    out.push_str(&format!("\n## Streams left out, and ASR subtitles (Table 2; the weak-supervision model)\n\n{TABLE_HEAD}\n"));
    for row in &r.ablations {
        if let Some(s) = &row.stats {
            out.push_str(&table_row(&row.name, s));
            out.push('\n');
        }
    }
    if !r.simulated_success.is_empty() {
        out.push_str("\n## Task success by simulating the generated plans (Table 3; the weak-supervision model)\n\n| | success |\n|---|---|\n");
        for (name, v) in &r.simulated_success {
            out.push_str(&format!("| {name} | {:.3} ± {:.3} |\n", v.mean, v.std));
        }
    }
    if let Some(c) = &r.caption_meteor {
        out.push_str(&format!(
            "\n## Captions\n\nThe multi-task model's caption decoder on held-out web videos: METEOR {:.3} ± {:.3}.\n",
            c.mean, c.std
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corrupted_subtitles_reach_about_the_asked_word_error_rate() {
        let text = "now pour some milk into the bowl and then put the cup on the tray ".repeat(40);
        let filler: Vec<String> = ["uh", "the", "a", "cap"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let noisy = corrupt_words(&text, PAPER_ASR_WER, &filler, &mut rng);
        let r: Vec<&str> = text.split_whitespace().collect();
        let h: Vec<&str> = noisy.split_whitespace().collect();
        let wer = crate::metrics::edit_distance(&h, &r) as f64 / r.len() as f64;
        assert!((wer - PAPER_ASR_WER).abs() < 0.05, "WER {wer}");
        let again = corrupt_words(
            &text,
            PAPER_ASR_WER,
            &filler,
            &mut ChaCha8Rng::seed_from_u64(1),
        );
        assert_eq!(noisy, again);
    }
}
