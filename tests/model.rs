//! The action-sequence model: sizes as model-spec.md counts them, gradients in every mode, a
//! tiny model overfitting a tiny dataset, the Gumbel-softmax path against finite differences,
//! task-knowledge masking, the KV cache against teacher forcing, checkpoints and
//! reproducibility.

use std::collections::HashSet;

use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use sous::features::npy::Matrix;
use sous::metrics::Meteor;
use sous::model::data::{Example, batch_inputs};
use sous::model::layers::Ctx;
use sous::model::memory::{MemoryRule, NarrationMemory, Repeats, VERB_CONFIDENCE, VERB_THRESHOLDS};
use sous::model::net::Inputs;
use sous::model::net::Memories;
use sous::model::train::{Mode, TrainOptions, choose_memory, evaluate, train, train_classifier};
use sous::model::vocab::{ActionVocab, BOS, SEP, WordVocab};
use sous::model::{
    ClauseSplit, DecodeOptions, Model, ModelConfig, Vocabularies, checkpoint, grammar_mask,
    smoothed_ce,
};
use sous::steps::Vocabulary;

fn params(name: &str) -> usize {
    let mut c = ModelConfig::preset(name).unwrap();
    if name != "paper" {
        c.text_in = Some(300);
    }
    let vocab = Vocabularies {
        actions: ActionVocab {
            verbs: (0..97).map(|i| format!("v{i}")).collect(),
            nouns: (0..300).map(|i| format!("n{i}")).collect(),
        },
        captions: WordVocab::from_words((0..5000).map(|i| format!("w{i}")).collect()),
        subtitles: WordVocab::from_words(vec![]),
        lexicon: None,
        text_states: None,
    };
    Model::new(c, vocab, 0, &Device::Cpu)
        .unwrap()
        .params
        .count()
}

#[test]
fn parameter_counts_follow_the_specification() {
    assert_eq!(params("paper"), 70_334_355);
    assert_eq!(params("small"), 10_588_827);
    assert_eq!(params("tiny"), 1_158_267);
}

/// The largest absolute difference between two tensors of one shape.
fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

fn random_matrix(rng: &mut impl Rng, rows: usize, cols: usize) -> Matrix {
    Matrix {
        rows,
        cols,
        data: (0..rows * cols)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect(),
    }
}

/// Six clips whose features tell their actions apart; two have captions only.
fn dataset(vocab: &Vocabulary, actions: &ActionVocab) -> Vec<Example> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let texts = [
        ("take cup", "take the cup", "the cup"),
        ("pour milk cup", "pour milk in the cup", "milk now"),
        ("take bowl, put bowl", "move the bowl", "the bowl"),
        ("wash plate", "wash the plate", "the plate"),
        ("", "pour the coffee", "coffee"),
        ("", "cut the bread", "bread"),
    ];
    texts
        .iter()
        .enumerate()
        .map(|(i, (act, cap, sub))| {
            let mut visual = random_matrix(&mut rng, 3 + i % 2, 12);
            visual.data[0] = i as f32 * 2.0;
            Example {
                id: format!("clip{i}"),
                visual: Some(visual),
                audio: Some(random_matrix(&mut rng, 4, 8)),
                text_vectors: None,
                subtitle: Some(sub.to_string()),
                actions: (!act.is_empty()).then(|| actions.encode_text(act, vocab).unwrap()),
                action_text: (!act.is_empty()).then(|| act.to_string()),
                caption: Some(cap.to_string()),
            }
        })
        .collect()
}

fn tiny_model(seed: u64) -> (Model, Vec<Example>, Vocabulary) {
    let vocab = Vocabulary::epic100();
    let actions = ActionVocab::from_vocabulary(&vocab);
    let examples = dataset(&vocab, &actions);
    let captions = WordVocab::build(examples.iter().filter_map(|e| e.caption.as_deref()), 64);
    let subtitles = WordVocab::build(examples.iter().filter_map(|e| e.subtitle.as_deref()), 64);
    let mut c = ModelConfig::preset("tiny").unwrap();
    c.visual_in = 12;
    c.audio_in = 8;
    c.text_in = None;
    c.v_act = actions.len();
    c.v_cap = captions.len();
    c.v_txt = subtitles.len();
    c.max_len = 12;
    let v = Vocabularies::new(actions, captions, subtitles);
    (
        Model::new(c, v, seed, &Device::Cpu).unwrap(),
        examples,
        vocab,
    )
}

/// The network inputs of `example` alone, every stream kept, on the CPU.
fn inputs_of(model: &Model, example: &Example) -> candle_core::Result<Inputs> {
    batch_inputs(
        &[example],
        &model.config,
        &model.vocab,
        &HashSet::new(),
        &Device::Cpu,
    )
}

fn options(mode: Mode, epochs: usize, out: &std::path::Path) -> TrainOptions {
    TrainOptions {
        mode,
        epochs,
        batch_size: 3,
        lr: 1e-3,
        schedule: sous::model::train::LrSchedule::CONSTANT,
        seed: 5,
        drop: HashSet::new(),
        out: out.to_path_buf(),
        progress: false,
        control: None,
    }
}

#[test]
fn every_parameter_gets_a_gradient_in_each_mode() {
    let (mut model, examples, _) = tiny_model(1);
    let dir = tempfile::tempdir().unwrap();
    train_classifier(&mut model, &examples, 1, 6, 1e-3, 3).unwrap();
    for (mode, prefixes) in [
        (Mode::Baseline, vec!["E.", "T.", "Dact."]),
        (Mode::Multitask, vec!["E.", "T.", "Dact.", "Dcap."]),
        (Mode::Weak, vec!["E.", "T.", "Dact.", "Dcap."]),
    ] {
        let batch: Vec<&Example> = examples.iter().collect();
        let ctx = Ctx::train(0.0, 1);
        assert!(ctx.grad);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let loss =
            sous::model::train::batch_loss_for_tests(&model, &batch, mode, &ctx, &mut rng).unwrap();
        let grads = loss.backward().unwrap();
        for (name, var) in model.params.named() {
            // A key bias adds the same amount to every score of a query, which softmax
            // ignores: its gradient is zero by construction (in BMT as well).
            if !prefixes.iter().any(|p| name.starts_with(p)) || name.ends_with(".k.bias") {
                continue;
            }
            let g = grads
                .get(var.as_tensor())
                .unwrap_or_else(|| panic!("{mode:?}: no gradient for {name}"));
            let norm = g
                .sqr()
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(norm > 0.0, "{mode:?}: zero gradient for {name}");
        }
    }
    drop(dir);
}

#[test]
fn the_classifier_gets_gradients_and_learns() {
    let (mut model, examples, _) = tiny_model(2);
    let losses = train_classifier(&mut model, &examples, 60, 4, 1e-2, 1).unwrap();
    assert!(losses.last().unwrap() < &(losses[0] * 0.7), "{losses:?}");
}

#[test]
fn a_tiny_model_overfits_a_tiny_dataset_and_reloads_identically() {
    let (mut model, examples, _) = tiny_model(3);
    let dir = tempfile::tempdir().unwrap();
    let mut opts = options(Mode::Multitask, 150, dir.path());
    opts.lr = 1e-3;
    opts.batch_size = 6;
    model.config.dropout = 0.0;
    model.config.label_smoothing = 0.0;
    let logs = train(&mut model, &examples, None, &opts).unwrap();
    assert!(logs.last().unwrap().loss < 0.05, "{:?}", logs.last());
    let meteor = Meteor::english();
    let (scores, rows) = evaluate(
        &model,
        &examples,
        &HashSet::new(),
        &DecodeOptions::default(),
        &meteor,
    )
    .unwrap();
    for r in &rows {
        assert_eq!(r.hypothesis, r.reference, "{}", r.id);
    }
    assert_eq!(scores.task_success, 1.0);
    assert!(dir.path().join("train.jsonl").is_file() && dir.path().join("loss.png").is_file());

    // Save -> load gives the same outputs (the checkpoint holds the last, best epoch).
    let saved = dir.path().join("again");
    checkpoint::save(&model, &saved).unwrap();
    let loaded = checkpoint::load(&saved, &Device::Cpu).unwrap();
    for e in &examples {
        let inputs = inputs_of(&model, e).unwrap();
        let a = model.net.encode(&inputs, &Ctx::eval()).unwrap();
        let b = loaded.net.encode(&inputs, &Ctx::eval()).unwrap();
        assert_eq!(
            max_abs_diff(&a.visual.unwrap().x, &b.visual.unwrap().x),
            0.0
        );
        let opts = DecodeOptions {
            beam: 3,
            ..Default::default()
        };
        assert_eq!(
            model.generate(&inputs, &opts).unwrap(),
            loaded.generate(&inputs, &opts).unwrap()
        );
    }
}

#[test]
fn greedy_decoding_gives_each_token_its_probability_among_the_tokens_allowed_there() {
    let (model, examples, _) = tiny_model(5);
    let opts = DecodeOptions::default();
    for e in &examples[..3] {
        let inputs = inputs_of(&model, e).unwrap();
        let memories = model.encode(&inputs).unwrap();
        let scored = model.decode_greedy(&memories, &opts).unwrap();
        let tokens: Vec<u32> = scored.iter().map(|&(t, _)| t).collect();
        assert!(!tokens.is_empty());
        assert_eq!(tokens, model.decode_actions(&memories, &opts).unwrap());
        // The teacher-forced log-probabilities, renormalised over what the grammar allows.
        let fed: Vec<u32> = std::iter::once(BOS).chain(tokens.iter().copied()).collect();
        let logp = teacher_forced_as_cached(&model, &memories, &fed);
        let mut mask = vec![0f32; model.vocab.actions.len()];
        for (i, &(token, p)) in scored.iter().enumerate() {
            let lp: Vec<f32> = logp.get(0).unwrap().get(i).unwrap().to_vec1().unwrap();
            grammar_mask(&model.vocab.actions, &tokens[..i], &opts, &mut mask);
            let allowed: f32 = lp
                .iter()
                .zip(&mask)
                .filter(|(_, m)| m.is_finite())
                .map(|(l, _)| l.exp())
                .sum();
            let want = lp[token as usize].exp() / allowed;
            assert!(
                (p - want).abs() < 1e-4,
                "{}: token {i}: {p} vs {want}",
                e.id
            );
            assert!(p > 0.0 && p <= 1.0);
        }
    }
}

#[test]
fn a_steps_confidence_is_its_probability_and_its_alternatives_agree_with_teacher_forcing() {
    let (model, examples, _) = tiny_model(5);
    let opts = DecodeOptions::default();
    for e in &examples[..3] {
        let inputs = inputs_of(&model, e).unwrap();
        let memories = model.encode(&inputs).unwrap();
        let scored = model.decode_greedy(&memories, &opts).unwrap();
        let tokens: Vec<u32> = scored.iter().map(|&(t, _)| t).collect();
        let scores = model.score_steps(&memories, &tokens, &opts, 3).unwrap();
        let steps: Vec<&[u32]> = tokens.split(|&t| t == SEP).collect();
        assert_eq!(scores.len(), steps.len(), "{}", e.id);
        let mut at = 0;
        for (k, (step, score)) in steps.iter().zip(&scores).enumerate() {
            // The tokens' probabilities times the step's end (<sep> or </s>, at least <sep>).
            let tokens_p: f32 = scored[at..at + step.len()].iter().map(|s| s.1).product();
            let end_sep = scored.get(at + step.len()).map_or(0.0, |s| s.1);
            assert!(score.probability <= tokens_p + 1e-5, "{}: step {k}", e.id);
            assert!(
                score.probability >= tokens_p * end_sep - 1e-5,
                "{}: step {k}",
                e.id
            );
            assert!(score.probability > 0.0 && score.probability <= 1.0);
            let mut total = score.probability;
            let mut last = f32::INFINITY;
            for (alt, p) in &score.alternatives {
                assert_ne!(alt.as_slice(), *step, "the step itself is no alternative");
                assert!(*p > 0.0 && *p <= last, "most probable first");
                last = *p;
                total += p;
                // Scored in its place by teacher forcing, the alternative has the beam's figure.
                let mut forced = tokens[..at].to_vec();
                forced.extend(alt);
                let again = model.score_steps(&memories, &forced, &opts, 0).unwrap();
                assert!(
                    (again[k].probability - p).abs() < 1e-4 * p.max(1e-3),
                    "{}: step {k}: {} vs {p}",
                    e.id,
                    again[k].probability
                );
            }
            assert!(total <= 1.0 + 1e-4, "{}: step {k}: {total}", e.id);
            at += step.len() + 1;
        }
    }
}

#[test]
fn the_steps_allowed_in_one_place_have_probabilities_that_sum_to_one() {
    let (model, examples, _) = tiny_model(6);
    let actions = &model.vocab.actions;
    let noun = |k: &str| actions.nouns.iter().position(|n| n == k).unwrap();
    let (bowl, cup) = (noun("bowl"), noun("cup"));
    // Two verbs and two nouns: 2 x ([bowl], [cup], [bowl cup], [cup bowl]) = 8 steps.
    let opts = DecodeOptions {
        allowed_verbs: Some(HashSet::from([0, 1])),
        allowed_nouns: Some(HashSet::from([bowl, cup])),
        ..DecodeOptions::default()
    };
    let inputs = inputs_of(&model, &examples[1]).unwrap();
    let memories = model.encode(&inputs).unwrap();
    let first = [actions.verb_token(0), actions.noun_token(bowl)];
    let second = [actions.verb_token(1), actions.noun_token(cup)];
    let tokens = [first.as_slice(), &[SEP], second.as_slice()].concat();
    let scores = model.score_steps(&memories, &tokens, &opts, 20).unwrap();
    assert_eq!(scores.len(), 2);
    for score in &scores {
        assert_eq!(score.alternatives.len(), 7, "{:?}", score.alternatives);
        let total: f32 = score.probability + score.alternatives.iter().map(|a| a.1).sum::<f32>();
        assert!((total - 1.0).abs() < 1e-4, "{total}");
        for (alt, _) in &score.alternatives {
            let nouns = &alt[1..];
            assert!(!nouns.is_empty() && nouns.len() <= 2);
            assert!(
                nouns
                    .iter()
                    .all(|&t| t == actions.noun_token(bowl) || t == actions.noun_token(cup))
            );
        }
    }
    // A noun outside the task knowledge is a step decoding cannot write.
    let plate = [actions.verb_token(0), actions.noun_token(noun("plate"))];
    let outside = model.score_steps(&memories, &plate, &opts, 0).unwrap();
    assert_eq!(outside[0].probability, 0.0);
}

#[test]
fn generated_steps_come_with_one_score_a_step() {
    let (model, examples, _) = tiny_model(5);
    let opts = DecodeOptions::default();
    let inputs = inputs_of(&model, &examples[2]).unwrap();
    let (text, scores) = model.generate_scored(&inputs, None, &opts, 2).unwrap();
    assert_eq!(text, model.generate(&inputs, &opts).unwrap());
    assert_eq!(scores.len(), text.split(", ").count(), "{text}");
    for (step, s) in text.split(", ").zip(&scores) {
        assert!(s.alternatives.len() <= 2);
        for (alt, p) in &s.alternatives {
            assert!(!alt.is_empty() && alt != step, "{step}: {alt}");
            assert!(*p > 0.0 && *p <= 1.0);
        }
    }
}

#[test]
fn training_is_reproducible_for_a_seed() {
    let run = || {
        let (mut model, examples, _) = tiny_model(4);
        let dir = tempfile::tempdir().unwrap();
        let logs = train(
            &mut model,
            &examples,
            None,
            &options(Mode::Multitask, 3, dir.path()),
        )
        .unwrap();
        let w = model
            .params
            .named()
            .into_iter()
            .map(|(_, v)| v.flatten_all().unwrap().to_vec1::<f32>().unwrap())
            .collect::<Vec<_>>();
        (logs.iter().map(|l| l.loss).collect::<Vec<_>>(), w)
    };
    assert_eq!(run(), run());
}

/// The action decoder's teacher-forced log-probabilities `(1, L, V)` of `tokens`, after
/// checking that decoding them one by one through the KV cache scores the same.
fn teacher_forced_as_cached(model: &Model, memories: &Memories, tokens: &[u32]) -> Tensor {
    let ctx = Ctx::eval();
    let ids = Tensor::from_vec(tokens.to_vec(), (1, tokens.len()), &Device::Cpu).unwrap();
    let full = model
        .net
        .actions
        .forward(&ids, &[tokens.to_vec()], memories, &ctx)
        .unwrap();
    let mut cache = model.net.actions.start(memories).unwrap();
    for (i, &t) in tokens.iter().enumerate() {
        let step = model
            .net
            .actions
            .step(
                &Tensor::from_vec(vec![t], (1, 1), &Device::Cpu).unwrap(),
                &mut cache,
                memories,
                &ctx,
            )
            .unwrap();
        let want = full.get(0).unwrap().get(i).unwrap();
        let diff = max_abs_diff(&step.squeeze(0).unwrap(), &want);
        assert!(diff < 1e-4, "position {i}: {diff}");
    }
    full
}

#[test]
fn the_kv_cache_decodes_what_teacher_forcing_scores() {
    let (model, examples, _) = tiny_model(5);
    let inputs = inputs_of(&model, &examples[1]).unwrap();
    let memories = model.net.encode(&inputs, &Ctx::eval()).unwrap();
    teacher_forced_as_cached(&model, &memories, &[BOS, 7, 30, 4, 9, 31]);
}

#[test]
fn task_knowledge_never_lets_a_masked_noun_through() {
    let (model, examples, _) = tiny_model(6);
    let allowed: HashSet<usize> = [
        model
            .vocab
            .actions
            .nouns
            .iter()
            .position(|n| n == "cup")
            .unwrap(),
        3,
    ]
    .into();
    let allowed_names: HashSet<&str> = allowed
        .iter()
        .map(|&i| model.vocab.actions.nouns[i].as_str())
        .collect();
    for e in &examples {
        for beam in [1, 4] {
            let inputs = inputs_of(&model, e).unwrap();
            let opts = DecodeOptions {
                beam,
                max_len: 12,
                allowed_nouns: Some(allowed.clone()),
                allowed_verbs: None,
            };
            let text = model.generate(&inputs, &opts).unwrap();
            for step in text.split(", ").filter(|s| !s.is_empty()) {
                for noun in step.split(' ').skip(1) {
                    assert!(allowed_names.contains(noun), "'{noun}' in '{text}'");
                }
            }
        }
    }
}

#[test]
fn the_gumbel_softmax_path_matches_finite_differences() {
    let (mut model, examples, _) = tiny_model(7);
    train_classifier(&mut model, &examples, 5, 6, 1e-3, 3).unwrap();
    let weak: Vec<&Example> = examples.iter().filter(|e| e.actions.is_none()).collect();
    let loss_at = |model: &Model| {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        sous::model::train::weak_loss_for_tests(model, &weak, &Ctx::eval_with_grad(), &mut rng)
            .unwrap()
    };
    let loss = loss_at(&model);
    let grads = loss.backward().unwrap();
    // A generator bias of the action decoder: the loss reaches it only through y_soft and S.
    let (_, var) = model
        .params
        .named()
        .into_iter()
        .find(|(n, _)| n == "Dact.generator.bias")
        .unwrap();
    let analytic = grads
        .get(var.as_tensor())
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    let base = var.as_tensor().to_vec1::<f32>().unwrap();
    let eps = 1e-2f32;
    let mut checked = 0;
    for i in (5..base.len()).step_by(7).take(6) {
        let mut plus = base.clone();
        plus[i] += eps;
        var.set(&Tensor::from_vec(plus, base.len(), &Device::Cpu).unwrap())
            .unwrap();
        let up = loss_at(&model).to_scalar::<f32>().unwrap();
        let mut minus = base.clone();
        minus[i] -= eps;
        var.set(&Tensor::from_vec(minus, base.len(), &Device::Cpu).unwrap())
            .unwrap();
        let down = loss_at(&model).to_scalar::<f32>().unwrap();
        var.set(&Tensor::from_vec(base.clone(), base.len(), &Device::Cpu).unwrap())
            .unwrap();
        let numeric = (up - down) / (2.0 * eps);
        let tolerance = 0.05 * analytic[i].abs().max(numeric.abs()) + 1e-4;
        assert!(
            (numeric - analytic[i]).abs() <= tolerance,
            "bias {i}: numeric {numeric}, analytic {}",
            analytic[i]
        );
        checked += 1;
    }
    assert!(checked >= 5);
    assert!(analytic.iter().any(|g| g.abs() > 1e-6));
}

#[test]
fn smoothed_cross_entropy_without_smoothing_is_the_nll() {
    let logp = candle_nn::ops::log_softmax(
        &Tensor::from_vec(
            (0..2 * 3 * 6)
                .map(|i| (i as f32 * 0.37).sin())
                .collect::<Vec<_>>(),
            (2, 3, 6),
            &Device::Cpu,
        )
        .unwrap(),
        candle_core::D::Minus1,
    )
    .unwrap();
    let labels = vec![vec![2, 5, 1], vec![4, 1, 1]];
    let loss = smoothed_ce(&logp, &labels, 0.0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    let v = logp.to_vec3::<f32>().unwrap();
    let nll = -(v[0][0][2] + v[0][1][5] + v[1][0][4]) / 3.0;
    assert!((loss - nll).abs() < 1e-6, "{loss} vs {nll}");
}

#[test]
fn the_lexicon_input_reads_unseen_words_through_the_instances_and_needs_a_vocabulary() {
    let (model, examples, vocab) = tiny_model(6);
    let mut c = model.config.clone();
    c.text_lexicon = true;
    c.check().unwrap();
    let mut v = model.vocab.clone();
    v.lexicon = None;
    let mut lex_model = Model::new(c, v, 6, &Device::Cpu).unwrap();
    // The class rows are the action generator's: no parameter of its own.
    assert_eq!(lex_model.params.count(), model.params.count());
    let unseen = Example {
        subtitle: Some("grab the mug".into()),
        ..examples[0].clone()
    };
    let Err(err) = inputs_of(&lex_model, &unseen) else {
        panic!("a lexicon model ran without a vocabulary");
    };
    assert!(err.to_string().contains("instance lists"), "{err}");
    lex_model.vocab.attach_lexicon(&vocab);
    let text = |m: &Model, e: &Example| {
        m.net
            .encode(&inputs_of(m, e).unwrap(), &Ctx::eval())
            .unwrap()
            .text
            .unwrap()
            .x
    };
    // `grab` and `mug` are not subtitle words of the training clips (both `<unk>` in the
    // table), yet they name take and cup, so the two texts encode differently with the
    // lexicon and identically without it.
    let other = Example {
        subtitle: Some("zzz the yyy".into()),
        ..examples[0].clone()
    };
    let diff = |m: &Model| max_abs_diff(&text(m, &unseen), &text(m, &other));
    assert_eq!(diff(&model), 0.0);
    assert!(diff(&lex_model) > 1e-3);

    // Every parameter still gets a gradient, the tied class rows through both paths.
    let batch: Vec<&Example> = examples.iter().collect();
    let ctx = Ctx::train(0.0, 1);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let loss = sous::model::train::batch_loss_for_tests(
        &lex_model,
        &batch,
        Mode::Baseline,
        &ctx,
        &mut rng,
    )
    .unwrap();
    let grads = loss.backward().unwrap();
    for (name, var) in lex_model.params.named() {
        if !["E.", "T.", "Dact."].iter().any(|p| name.starts_with(p)) || name.ends_with(".k.bias") {
            continue;
        }
        assert!(
            grads.get(var.as_tensor()).is_some(),
            "no gradient for {name}"
        );
    }

    // A checkpoint keeps the flag, and loading it for a vocabulary attaches the lexicon.
    let dir = tempfile::tempdir().unwrap();
    checkpoint::save(&lex_model, dir.path()).unwrap();
    let loaded = checkpoint::load_for(dir.path(), &Device::Cpu, &vocab).unwrap();
    assert!(loaded.config.text_lexicon);
    assert_eq!(diff(&loaded), diff(&lex_model));
}

#[test]
fn input_standardisation_is_fitted_kept_in_the_checkpoint_and_applied() {
    use sous::model::net::{FeatureStats, InputStats};
    // Two rows of 2 columns: means 2 and 10, sample stds sqrt(2) and 0 (floored).
    let m = Matrix::from_rows(&[vec![1.0, 10.0], vec![3.0, 10.0]], 2);
    let s = FeatureStats::fit(std::iter::once(&m), 2).unwrap();
    assert_eq!(s.mean, [2.0, 10.0]);
    assert!((s.std[0] - 2f32.sqrt()).abs() < 1e-6);
    assert!((s.std[1] - 0.1 * 2f32.sqrt() / 2.0).abs() < 1e-6, "{s:?}");
    assert!(FeatureStats::fit(std::iter::once(&Matrix::zeros(1, 2)), 2).is_none());

    let (plain, examples, _) = tiny_model(4);
    let mut model = plain.clone();
    let stats = InputStats {
        visual: FeatureStats::fit(examples.iter().filter_map(|e| e.visual.as_ref()), 12),
        audio: FeatureStats::fit(examples.iter().filter_map(|e| e.audio.as_ref()), 8),
    };
    assert!(stats.visual.is_some() && stats.audio.is_some());
    model.set_input_stats(stats.clone()).unwrap();
    let wrong = InputStats {
        visual: stats.audio.clone(),
        audio: None,
    };
    assert!(
        plain.clone().set_input_stats(wrong).is_err(),
        "8 stats for 12 columns"
    );

    let inputs = inputs_of(&model, &examples[0]).unwrap();
    let encode = |m: &Model| {
        m.net
            .encode(&inputs, &Ctx::eval())
            .unwrap()
            .visual
            .unwrap()
            .x
    };
    assert!(max_abs_diff(&encode(&plain), &encode(&model)) > 1e-3);

    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("m");
    checkpoint::save(&model, &saved).unwrap();
    let loaded = checkpoint::load(&saved, &Device::Cpu).unwrap();
    assert_eq!(loaded.input_stats(), &stats);
    assert_eq!(max_abs_diff(&encode(&model), &encode(&loaded)), 0.0);

    // A checkpoint with half of a stream's statistics is refused, naming the file.
    let weights = saved.join(checkpoint::WEIGHTS_FILE);
    let mut tensors = candle_core::safetensors::load(&weights, &Device::Cpu).unwrap();
    tensors.remove("stats.audio.std").unwrap();
    candle_core::safetensors::save(&tensors, &weights).unwrap();
    let err = checkpoint::load(&saved, &Device::Cpu)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("model.safetensors") && err.contains("stats.audio.std"),
        "{err}"
    );
}

#[test]
fn memory_norm_normalises_the_audio_visual_memories_and_keeps_the_seeded_parameters() {
    let (plain, examples, _) = tiny_model(6);
    let mut config = plain.config.clone();
    config.memory_norm = true;
    let normed = Model::new(config, plain.vocab.clone(), 6, &Device::Cpu).unwrap();
    let named = |m: &Model| -> std::collections::BTreeMap<String, Tensor> {
        m.params
            .named()
            .into_iter()
            .map(|(k, v)| (k, v.as_tensor().clone()))
            .collect()
    };
    let (a, b) = (named(&plain), named(&normed));
    assert_eq!(b.len(), a.len() + 4, "two affine layer norms");
    for (name, t) in &a {
        assert_eq!(
            max_abs_diff(t, &b[name]),
            0.0,
            "{name} keeps its seeded value"
        );
    }
    assert!(b.contains_key("E.ln_out_a.weight") && b.contains_key("E.ln_out_v.bias"));
    let inputs = inputs_of(&normed, &examples[0]).unwrap();
    let m = normed.net.encode(&inputs, &Ctx::eval()).unwrap();
    for x in [m.audio.unwrap().x, m.visual.unwrap().x] {
        let rows = x.squeeze(0).unwrap().to_vec2::<f32>().unwrap();
        for r in rows {
            let mean = r.iter().sum::<f32>() / r.len() as f32;
            let var = r.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / r.len() as f32;
            assert!(
                mean.abs() < 1e-4 && (var - 1.0).abs() < 1e-2,
                "{mean} {var}"
            );
        }
    }
}

#[test]
fn the_copy_head_copies_the_classes_the_words_name_and_keeps_a_distribution() {
    let (model, examples, vocab) = tiny_model(7);
    let mut c = model.config.clone();
    c.copy_lexicon = true;
    let err = c.check().unwrap_err();
    assert!(err.contains("copy_lexicon needs text_lexicon"), "{err}");
    c.text_lexicon = true;
    c.check().unwrap();
    let mut lex_config = c.clone();
    lex_config.copy_lexicon = false;
    let mut v = model.vocab.clone();
    v.attach_lexicon(&vocab);
    let lex_model = Model::new(lex_config, v.clone(), 7, &Device::Cpu).unwrap();
    let copy_model = Model::new(c, v, 7, &Device::Cpu).unwrap();
    // Its parameters are drawn after every other, which keep their seeded values.
    let lex_params: std::collections::HashMap<String, Vec<f32>> = lex_model
        .params
        .named()
        .into_iter()
        .map(|(n, v)| (n, v.as_tensor().flatten_all().unwrap().to_vec1().unwrap()))
        .collect();
    for (name, var) in copy_model.params.named() {
        let values: Vec<f32> = var.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
        match lex_params.get(&name) {
            Some(want) => assert_eq!(&values, want, "{name} changed"),
            None => assert!(name.starts_with("Dact.copy."), "new parameter {name}"),
        }
    }

    let log_probs = |m: &Model, subtitle: &str| {
        let e = Example {
            subtitle: Some(subtitle.into()),
            ..examples[0].clone()
        };
        let inputs = inputs_of(m, &e).unwrap();
        let memories = m.net.encode(&inputs, &Ctx::eval()).unwrap();
        // The cached steps score what teacher forcing does.
        teacher_forced_as_cached(m, &memories, &[BOS, 7, 30, SEP, 9])
            .get(0)
            .unwrap()
            .to_vec2::<f32>()
            .unwrap()
    };
    let set_gate = |bias: f32| {
        for (name, var) in copy_model.params.named() {
            if name == "Dact.copy.gate.weight" {
                var.set(&var.as_tensor().zeros_like().unwrap()).unwrap();
            }
            if name == "Dact.copy.gate.bias" {
                var.set(&Tensor::new(&[bias], &Device::Cpu).unwrap())
                    .unwrap();
            }
        }
    };
    // `grab` names take and `mug` names cup, though neither is a subtitle word of the
    // training clips.
    let actions = &copy_model.vocab.actions;
    let index = |keys: &[String], key: &str| keys.iter().position(|k| k == key).unwrap();
    let take = actions.verb_token(index(&actions.verbs, "take")) as usize;
    let cup = actions.noun_token(index(&actions.nouns, "cup")) as usize;
    for subtitle in ["grab the mug", "zzz the yyy"] {
        for row in log_probs(&copy_model, subtitle) {
            let total: f32 = row.iter().map(|l| l.exp()).sum();
            assert!((total - 1.0).abs() < 1e-4, "{subtitle}: sums to {total}");
        }
    }
    // All copy: every position's mass is on the named classes, on the one class when one
    // word names a class.
    set_gate(-40.0);
    for row in log_probs(&copy_model, "grab the mug") {
        let named = row[take].exp() + row[cup].exp();
        assert!(named > 0.999, "{named}");
    }
    for row in log_probs(&copy_model, "zzz the mug") {
        assert!(row[cup].exp() > 0.999, "{}", row[cup].exp());
    }
    // No word names a class: nothing to copy, the generator's distribution whatever the
    // gate says.
    let generated = log_probs(&copy_model, "zzz the yyy");
    set_gate(40.0);
    let all_generated = log_probs(&copy_model, "zzz the yyy");
    for (a, b) in generated
        .iter()
        .flatten()
        .zip(all_generated.iter().flatten())
    {
        assert!((a - b).abs() < 1e-4, "{a} vs {b}");
    }
    // The head learns: every copy parameter gets a gradient.
    set_gate(0.0);
    let mut m = copy_model.clone();
    m.vocab.attach_lexicon(&vocab);
    let batch: Vec<&Example> = examples.iter().collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let loss = sous::model::train::batch_loss_for_tests(
        &m,
        &batch,
        Mode::Baseline,
        &Ctx::train(0.0, 1),
        &mut rng,
    )
    .unwrap();
    let grads = loss.backward().unwrap();
    for (name, var) in m.params.named() {
        if name.starts_with("Dact.copy.") {
            assert!(
                grads.get(var.as_tensor()).is_some(),
                "no gradient for {name}"
            );
        }
    }
    // A checkpoint keeps the head.
    let dir = tempfile::tempdir().unwrap();
    checkpoint::save(&copy_model, dir.path()).unwrap();
    let loaded = checkpoint::load_for(dir.path(), &Device::Cpu, &vocab).unwrap();
    assert!(loaded.config.copy_lexicon);
    assert_eq!(
        log_probs(&loaded, "grab the mug"),
        log_probs(&copy_model, "grab the mug")
    );
}

#[test]
fn clause_positions_tell_the_decoder_which_step_it_writes() {
    let (model, examples, vocab) = tiny_model(8);
    let mut c = model.config.clone();
    c.clause_positions = true;
    c.check().unwrap();
    let mut vectors = c.clone();
    vectors.text_in = Some(300);
    let err = vectors.check().unwrap_err();
    assert!(
        err.contains("clause_positions needs a learned word table"),
        "{err}"
    );
    let mut v = model.vocab.clone();
    v.attach_lexicon(&vocab);
    let m = Model::new(c, v, 8, &Device::Cpu).unwrap();
    // One table of its own, drawn after every other parameter.
    let new: Vec<String> = m
        .params
        .named()
        .into_iter()
        .map(|(n, _)| n)
        .filter(|n| !model.params.named().iter().any(|(o, _)| o == n))
        .collect();
    assert_eq!(new, ["T.clause.weight"]);

    let encode = |m: &Model, subtitle: &str| {
        let e = Example {
            subtitle: Some(subtitle.into()),
            ..examples[0].clone()
        };
        let inputs = inputs_of(m, &e).unwrap();
        m.net.encode(&inputs, &Ctx::eval()).unwrap()
    };
    // The same words in other clauses encode differently; without the flag they do not.
    let text = |m: &Model, s: &str| encode(m, s).text.unwrap().x;
    let (one, two) = ("the cup the bowl", "the cup, the bowl");
    assert!(max_abs_diff(&text(&m, one), &text(&m, two)) > 1e-3);
    assert_eq!(max_abs_diff(&text(&model, one), &text(&model, two)), 0.0);

    // The cached steps count the <sep>s as teacher forcing does.
    let memories = encode(&m, two);
    let full = teacher_forced_as_cached(&m, &memories, &[BOS, 7, 30, SEP, 9, 31, SEP, 8]);
    let ctx = Ctx::eval();
    // The step index changes what follows a <sep>: the same tokens scored as one step differ.
    let same = vec![BOS, 7, 30, 9, 31, 9, 8, 8];
    let ids = Tensor::from_vec(same.clone(), (1, same.len()), &Device::Cpu).unwrap();
    let other = m
        .net
        .actions
        .forward(&ids, std::slice::from_ref(&same), &memories, &ctx)
        .unwrap();
    let at = |t: &Tensor, i: usize| t.get(0).unwrap().get(i).unwrap();
    assert!(max_abs_diff(&at(&full, 2), &at(&other, 2)) < 1e-6);
    assert!(max_abs_diff(&at(&full, 4), &at(&other, 4)) > 1e-4);

    // Beam search's reordering carries each row's step count with its self-attention cache.
    let pair = memories.repeat(2).unwrap();
    let feed = |cache: &mut sous::model::net::DecoderCache, ids: [u32; 2]| {
        let ids = Tensor::from_vec(ids.to_vec(), (2, 1), &Device::Cpu).unwrap();
        m.net.actions.step(&ids, cache, &pair, &ctx).unwrap()
    };
    let mut swapped = m.net.actions.start(&pair).unwrap();
    feed(&mut swapped, [BOS, BOS]);
    feed(&mut swapped, [SEP, 7]);
    let index = Tensor::from_vec(vec![1u32, 0], 2, &Device::Cpu).unwrap();
    sous::model::net::Decoder::reorder(&mut swapped, &index).unwrap();
    let after_swap = feed(&mut swapped, [9, 9]);
    let mut direct = m.net.actions.start(&pair).unwrap();
    feed(&mut direct, [BOS, BOS]);
    feed(&mut direct, [7, SEP]);
    let after_direct = feed(&mut direct, [9, 9]);
    assert!(max_abs_diff(&after_swap, &after_direct) < 1e-5);
    assert!(max_abs_diff(&after_direct.get(0).unwrap(), &after_direct.get(1).unwrap()) > 1e-4);

    // A checkpoint keeps the flag and the table.
    let dir = tempfile::tempdir().unwrap();
    checkpoint::save(&m, dir.path()).unwrap();
    let loaded = checkpoint::load_for(dir.path(), &Device::Cpu, &vocab).unwrap();
    assert!(loaded.config.clause_positions);
    assert_eq!(max_abs_diff(&text(&loaded, two), &text(&m, two)), 0.0);
}

#[test]
fn clauses_split_at_verbs_do_not_read_punctuation() {
    let (model, examples, vocab) = tiny_model(8);
    let mut c = model.config.clone();
    c.clause_positions = true;
    c.clause_split = ClauseSplit::Verbs;
    let err = c.check().unwrap_err();
    assert!(err.contains("needs text_lexicon"), "{err}");
    c.text_lexicon = true;
    c.check().unwrap();
    let mut v = model.vocab.clone();
    v.attach_lexicon(&vocab);
    let verbs = Model::new(c.clone(), v.clone(), 8, &Device::Cpu).unwrap();
    let mut p = c.clone();
    p.clause_split = ClauseSplit::Punctuation;
    let punctuation = Model::new(p, v, 8, &Device::Cpu).unwrap();
    let text = |m: &Model, subtitle: &str| {
        let e = Example {
            subtitle: Some(subtitle.into()),
            ..examples[0].clone()
        };
        let inputs = inputs_of(m, &e).unwrap();
        m.net.encode(&inputs, &Ctx::eval()).unwrap().text.unwrap().x
    };
    // A transcriber's comma inside a step changes nothing.
    let (spoken, cut) = ("take the cup wash the cup", "take the, cup wash the cup");
    assert_eq!(max_abs_diff(&text(&verbs, spoken), &text(&verbs, cut)), 0.0);
    assert!(max_abs_diff(&text(&punctuation, spoken), &text(&punctuation, cut)) > 1e-3);
    // Without a comma, the punctuation split sees one clause and the verbs two.
    assert!(max_abs_diff(&text(&verbs, spoken), &text(&punctuation, spoken)) > 1e-3);
    // The split is kept with the checkpoint; one written before it reads as punctuation.
    let dir = tempfile::tempdir().unwrap();
    checkpoint::save(&verbs, dir.path()).unwrap();
    let loaded = checkpoint::load_for(dir.path(), &Device::Cpu, &vocab).unwrap();
    assert_eq!(loaded.config.clause_split, ClauseSplit::Verbs);
    let json: serde_json::Value = serde_json::to_value(&punctuation.config).unwrap();
    assert!(json.get("clause_split").is_none(), "{json}");
}

#[test]
fn the_memorys_rule_and_verb_threshold_are_chosen_on_validation_as_evaluation_scores_them() {
    let (mut model, examples, vocab) = tiny_model(3);
    model.vocab.attach_lexicon(&vocab);
    let lexicon = sous::steps::Lexicon::new(&vocab);
    let table = NarrationMemory::from_pairs(
        [("the cup", "take cup"), ("wash the plate", "wash plate")],
        Some(&lexicon),
    );
    let val: Vec<Example> = examples
        .iter()
        .filter(|e| e.action_text.is_some())
        .cloned()
        .collect();
    let opts = DecodeOptions::within(&vocab, &model.vocab.actions, None);
    let meteor = Meteor::english();
    let (chosen, candidates) = choose_memory(
        &model,
        &table,
        &val,
        &opts,
        &meteor,
        &sous::progress::Progress::hidden(),
    )
    .unwrap();
    // The defaults first, every threshold under `parts`, then `whole` and `recalled`; steps
    // written again kept, then only as said.
    let per_repeats = VERB_THRESHOLDS.len() + 2;
    assert_eq!(candidates.len(), 2 * per_repeats);
    assert_eq!(
        (
            candidates[0].rule,
            candidates[0].verb_below,
            candidates[0].repeats
        ),
        (MemoryRule::Parts, VERB_CONFIDENCE, Repeats::Kept)
    );
    assert_eq!(candidates[per_repeats - 2].rule, MemoryRule::Whole);
    assert_eq!(candidates[per_repeats - 1].rule, MemoryRule::Recalled);
    assert_eq!(candidates[per_repeats].repeats, Repeats::AsSaid);
    assert_eq!(candidates.last().unwrap().rule, MemoryRule::Recalled);
    let best = candidates
        .iter()
        .map(|c| c.scores.task_success)
        .fold(f64::MIN, f64::max);
    let pick = candidates
        .iter()
        .find(|c| {
            c.rule == chosen.rule()
                && c.verb_below == chosen.verb_below()
                && c.repeats == chosen.repeats()
        })
        .unwrap();
    assert_eq!(pick.scores.task_success, best);
    // What the choice scored is what the model with that memory writes.
    for c in [pick, &candidates[0], candidates.last().unwrap()] {
        model.memory = Some(std::sync::Arc::new(
            table
                .clone()
                .with_rule(c.rule)
                .with_verb_below(c.verb_below)
                .with_repeats(c.repeats),
        ));
        let (scores, _) = evaluate(&model, &val, &HashSet::new(), &opts, &meteor).unwrap();
        assert_eq!(scores.task_success, c.scores.task_success);
        assert!((scores.meteor - c.scores.meteor).abs() < 1e-12);
    }
}

#[test]
fn the_shipped_configurations_load_and_fit_together() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let config: ModelConfig =
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        config
            .check()
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        n += 1;
    }
    assert!(n > 0);
}
