//! Training and evaluation examples from a clip manifest: features loaded and cut, targets
//! tokenised, and batches as network inputs.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use candle_core::{Device, Result as CandleResult, Tensor};

use super::Vocabularies;
use super::config::{ClauseSplit, ModelConfig};
use super::layers::{pad_batch, pad_tokens};
use super::net::{Inputs, LexiconInput, MAX_CLAUSES, Stream, TextInput};
use super::vocab::{ActionVocab, PAD, UNK};
use crate::data::{Clip, DataError, read_manifest};
use crate::features::npy::{self, Matrix};
use crate::features::text::{clause_indices, tokenize};
use crate::features::{FeatureError, LoadedFeatures, segment_rows};
use crate::steps::Vocabulary;

/// A clip's inputs and targets.
#[derive(Debug, Clone)]
pub struct Example {
    pub id: String,
    pub visual: Option<Matrix>,
    pub audio: Option<Matrix>,
    /// Precomputed subtitle vectors.
    pub text_vectors: Option<Matrix>,
    pub subtitle: Option<String>,
    /// Action tokens ending in `</s>`.
    pub actions: Option<Vec<u32>>,
    /// The actions as class keys, for scoring.
    pub action_text: Option<String>,
    pub caption: Option<String>,
}

/// A stream that can be left out (ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Modality {
    Audio,
    Video,
    Subtitle,
}

impl Modality {
    /// Parses `audio,video,subtitle`.
    pub fn parse_list(text: &str) -> std::result::Result<HashSet<Modality>, String> {
        text.split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| match s {
                "audio" => Ok(Modality::Audio),
                "video" | "visual" => Ok(Modality::Video),
                "subtitle" | "subtitles" | "text" => Ok(Modality::Subtitle),
                other => Err(format!(
                    "unknown stream '{other}': use audio, video or subtitle"
                )),
            })
            .collect()
    }
}

/// Why a dataset cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ExampleError {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Features(#[from] FeatureError),
    #[error(transparent)]
    Npy(#[from] npy::NpyError),
    #[error("{}: clip '{clip}': {message}", path.display())]
    Clip {
        path: PathBuf,
        clip: String,
        message: String,
    },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}

fn cut(m: &Matrix, duration: f64, clip: &Clip) -> Matrix {
    m.slice_rows(segment_rows(
        m.rows,
        duration,
        clip.start_secs,
        clip.end_secs,
    ))
}

/// Reads a manifest into examples, loading each clip's features. A clip whose actions name
/// a class outside `actions` (the model's action vocabulary) is an error: it cannot be learned.
pub fn load_examples(
    path: &Path,
    vocab: &Vocabulary,
    actions: &ActionVocab,
) -> Result<Vec<Example>, ExampleError> {
    read_examples(path, vocab, actions, false).map(|(examples, _)| examples)
}

/// Reads a manifest into examples to score a model on: a clip whose reference names a class
/// outside the model's action vocabulary keeps its reference (the model cannot write it, so
/// the scores count it as an error) and loses its tokens. Also returns how many clips did.
pub fn load_examples_to_score(
    path: &Path,
    vocab: &Vocabulary,
    actions: &ActionVocab,
) -> Result<(Vec<Example>, usize), ExampleError> {
    read_examples(path, vocab, actions, true)
}

fn read_examples(
    path: &Path,
    vocab: &Vocabulary,
    actions: &ActionVocab,
    score_unknown: bool,
) -> Result<(Vec<Example>, usize), ExampleError> {
    let clips = read_manifest(path)?;
    if clips.is_empty() {
        return Err(ExampleError::Invalid {
            path: path.to_path_buf(),
            message: "holds no clips".into(),
        });
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let mut folders: std::collections::HashMap<PathBuf, (f64, LoadedFeatures)> = Default::default();
    let mut out = Vec::with_capacity(clips.len());
    let mut outside = 0;
    for clip in clips {
        let clip_error = |message: String| ExampleError::Clip {
            path: path.to_path_buf(),
            clip: clip.id.clone(),
            message,
        };
        let (mut visual, mut audio, mut text_vectors) = (None, None, None);
        if let Some(f) = &clip.features {
            if let Some(dir) = &f.dir {
                let dir = base.join(dir);
                if !folders.contains_key(&dir) {
                    let (manifest, loaded) = LoadedFeatures::load(&dir)?;
                    folders.insert(dir.clone(), (manifest.duration_secs, loaded));
                }
                let (duration, loaded) = &folders[&dir];
                visual = loaded.visual.as_ref().map(|m| cut(m, *duration, &clip));
                audio = Some(cut(&loaded.audio, *duration, &clip));
            }
            if let Some(v) = &f.visual {
                visual = Some(npy::read_matrix(&base.join(v))?);
            }
            if let Some(a) = &f.audio {
                audio = Some(npy::read_matrix(&base.join(a))?);
            }
            if let Some(t) = &f.text {
                text_vectors = Some(npy::read_matrix(&base.join(t))?);
            }
        }
        let (action_tokens, action_text) = match &clip.actions {
            Some(text) => {
                let tokens = actions.encode_text(text, vocab).map_err(&clip_error)?;
                let normalised = ActionVocab::normalise(text, vocab).map_err(&clip_error)?;
                if tokens.contains(&UNK) {
                    if !score_unknown {
                        return Err(clip_error(format!(
                            "'{text}' uses a class the model's action vocabulary lacks"
                        )));
                    }
                    outside += 1;
                    (None, Some(normalised))
                } else {
                    (Some(tokens), Some(normalised))
                }
            }
            None => (None, None),
        };
        out.push(Example {
            id: clip.id.clone(),
            visual,
            audio,
            text_vectors,
            subtitle: clip.subtitle.clone(),
            actions: action_tokens,
            action_text,
            caption: clip.caption.clone().filter(|c| !c.trim().is_empty()),
        });
    }
    Ok((out, outside))
}

/// The widths the examples' streams have (all examples must agree), as
/// `(visual, audio, text vectors)`.
pub fn input_widths(examples: &[Example], path: &Path) -> Result<[Option<usize>; 3], ExampleError> {
    let mut widths = [None; 3];
    for e in examples {
        for (slot, m, what) in [
            (0, &e.visual, "visual"),
            (1, &e.audio, "audio"),
            (2, &e.text_vectors, "text"),
        ] {
            if let Some(m) = m {
                match widths[slot] {
                    None => widths[slot] = Some(m.cols),
                    Some(w) if w != m.cols => {
                        return Err(ExampleError::Clip {
                            path: path.to_path_buf(),
                            clip: e.id.clone(),
                            message: format!(
                                "its {what} features are {} wide, earlier clips' {w}",
                                m.cols
                            ),
                        });
                    }
                    _ => {}
                }
            }
        }
    }
    Ok(widths)
}

/// Checks that examples fit a model's input widths.
pub fn check_widths(
    examples: &[Example],
    config: &ModelConfig,
    path: &Path,
) -> Result<(), ExampleError> {
    let w = input_widths(examples, path)?;
    let wanted = [
        Some(config.visual_in),
        Some(config.audio_in),
        config.text_in,
    ];
    for (i, what) in ["visual", "audio", "text"].iter().enumerate() {
        if let (Some(have), Some(want)) = (w[i], wanted[i])
            && have != want
        {
            return Err(ExampleError::Invalid {
                path: path.to_path_buf(),
                message: format!("its {what} features are {have} wide; the model takes {want}"),
            });
        }
        if i == 2 && w[2].is_some() && config.text_in.is_none() {
            return Err(ExampleError::Invalid {
                path: path.to_path_buf(),
                message: "has text feature files, but the model learns its own word table".into(),
            });
        }
    }
    Ok(())
}

/// The part of a subtitle the model reads: its first [`crate::limits::MODEL_WORDS`] words
/// (the positional tables have [`super::net::MAX_POSITIONS`] rows). A slice of `text`.
pub fn model_text(text: &str) -> &str {
    let mut words = 0;
    let mut in_word = false;
    for (i, c) in text.char_indices() {
        if c.is_whitespace() {
            in_word = false;
        } else if !in_word {
            in_word = true;
            words += 1;
            if words > crate::limits::MODEL_WORDS {
                return text[..i].trim_end();
            }
        }
    }
    text
}

/// How many words of `text` the model leaves unread ([`model_text`]): 0 for most subtitles.
pub fn words_past_model(text: &str) -> usize {
    let kept = model_text(text).len();
    text[kept..].split_whitespace().count()
}

/// Builds network inputs for a batch. A stream is used when some example has it (and it is
/// not dropped); examples without it get one zero row.
pub fn batch_inputs(
    examples: &[&Example],
    config: &ModelConfig,
    vocab: &Vocabularies,
    drop: &HashSet<Modality>,
    device: &Device,
) -> CandleResult<Inputs> {
    let stream = |get: &dyn Fn(&Example) -> Option<&Matrix>,
                  width: usize|
     -> CandleResult<Option<Stream>> {
        if !examples.iter().any(|e| get(e).is_some()) {
            return Ok(None);
        }
        let max = super::net::MAX_POSITIONS;
        if let Some((e, m)) = examples
            .iter()
            .find_map(|e| get(e).filter(|m| m.rows > max).map(|m| (e, m)))
        {
            return Err(candle_core::Error::Msg(format!(
                "{}: a feature stream of {} rows, more than the model's {max} positions: cut it into shorter segments",
                e.id, m.rows
            )));
        }
        let zero = Matrix::zeros(1, width);
        let rows: Vec<&Matrix> = examples
            .iter()
            .map(|e| get(e).filter(|m| m.rows > 0).unwrap_or(&zero))
            .collect();
        let (x, lens) = pad_batch(&rows, device)?;
        Ok(Some(Stream { x, lens }))
    };
    let visual = if drop.contains(&Modality::Video) {
        None
    } else {
        stream(&|e| e.visual.as_ref(), config.visual_in)?
    };
    let audio = if drop.contains(&Modality::Audio) {
        None
    } else {
        stream(&|e| e.audio.as_ref(), config.audio_in)?
    };
    let text = if drop.contains(&Modality::Subtitle) {
        None
    } else {
        match config.text_in {
            Some(width) => stream(&|e| e.text_vectors.as_ref(), width)?.map(TextInput::Vectors),
            None => {
                let mut ids: Vec<Vec<u32>> = Vec::with_capacity(examples.len());
                // With `text_lexicon`: per word the classes it names.
                let mut classes: Vec<Vec<[u32; 2]>> = Vec::new();
                // With `clause_positions`: per word its clause.
                let mut clauses: Vec<Vec<u32>> = Vec::new();
                // With `text_states`: per word the pretrained encoder's state.
                let mut states: Vec<std::sync::Arc<Matrix>> = Vec::new();
                let encoder = match (config.text_states, &vocab.text_states) {
                    (Some(d), Some(s)) if s.encoder.dim() == d => Some(s),
                    (Some(d), Some(s)) => {
                        return Err(candle_core::Error::Msg(format!(
                            "the model reads {d}-d text encoder states and {} gives {}-d ones",
                            s.encoder.dir().display(),
                            s.encoder.dim()
                        )));
                    }
                    (Some(_), None) => {
                        return Err(candle_core::Error::Msg(format!(
                            "the model reads subtitles through a pretrained text encoder and none is loaded: {}",
                            crate::features::minilm::INSTALL_HINT
                        )));
                    }
                    (None, _) => None,
                };
                for e in examples {
                    let text = model_text(e.subtitle.as_deref().unwrap_or(""));
                    let mut tokens = tokenize(text);
                    // Punctuation makes tokens of its own: the table's rows are the bound.
                    tokens.truncate(super::net::MAX_POSITIONS);
                    let mut words = vocab.subtitles.encode_words(&tokens, false);
                    if let Some(encoder) = encoder {
                        let m = if tokens.is_empty() {
                            std::sync::Arc::new(Matrix::zeros(1, encoder.encoder.dim()))
                        } else {
                            encoder
                                .of(&tokens)
                                .map_err(|e| candle_core::Error::Msg(e.to_string()))?
                        };
                        states.push(m);
                    }
                    if words.is_empty() {
                        words.push(UNK);
                    }
                    if let (Some(lexicon), true) = (&vocab.lexicon, config.text_lexicon) {
                        let mut c = lexicon.encode(text);
                        c.resize(words.len(), [PAD, PAD]);
                        classes.push(c);
                    }
                    if config.clause_positions {
                        let split = match (config.clause_split, &vocab.lexicon) {
                            (ClauseSplit::Punctuation, _) => clause_indices(text),
                            (ClauseSplit::Verbs, Some(lexicon)) => lexicon.step_indices(text),
                            (ClauseSplit::Verbs, None) => {
                                return Err(candle_core::Error::Msg(
                                    "the model finds a subtitle's clauses through the step vocabulary's instance lists, and none was attached".into(),
                                ));
                            }
                        };
                        let mut c: Vec<u32> = split
                            .into_iter()
                            .map(|i| i.min(MAX_CLAUSES - 1) as u32)
                            .collect();
                        c.resize(words.len(), 0);
                        clauses.push(c);
                    }
                    ids.push(words);
                }
                let lens = ids.iter().map(Vec::len).collect();
                let lexicon = if config.text_lexicon {
                    if vocab.lexicon.is_none() {
                        return Err(candle_core::Error::Msg(
                            "the model reads subtitle words through the step vocabulary's instance lists, and none was attached".into(),
                        ));
                    }
                    Some(lexicon_input(&classes, device)?)
                } else {
                    None
                };
                let clauses = if config.clause_positions {
                    Some(pad_tokens(&clauses, 0, device)?)
                } else {
                    None
                };
                let states = if encoder.is_some() {
                    let rows: Vec<&Matrix> = states.iter().map(|m| m.as_ref()).collect();
                    Some(pad_batch(&rows, device)?.0)
                } else {
                    None
                };
                Some(TextInput::Tokens {
                    ids: pad_tokens(&ids, PAD, device)?,
                    lens,
                    lexicon,
                    clauses,
                    states,
                })
            }
        }
    };
    Ok(Inputs {
        visual,
        audio,
        text,
    })
}

/// Padded class tokens and their masks for a batch of subtitles.
fn lexicon_input(classes: &[Vec<[u32; 2]>], device: &Device) -> CandleResult<LexiconInput> {
    let pick = |k: usize| -> Vec<Vec<u32>> {
        classes
            .iter()
            .map(|row| row.iter().map(|c| c[k]).collect())
            .collect()
    };
    let mask = |tokens: &Tensor| -> CandleResult<Tensor> {
        tokens
            .ne(PAD)?
            .to_dtype(candle_core::DType::F32)?
            .unsqueeze(2)
    };
    let verbs = pad_tokens(&pick(0), PAD, device)?;
    let nouns = pad_tokens(&pick(1), PAD, device)?;
    Ok(LexiconInput {
        verb_mask: mask(&verbs)?,
        noun_mask: mask(&nouns)?,
        verbs,
        nouns,
    })
}

/// A teacher-forced decoder batch.
pub struct TeacherForcing {
    /// `(B, L)` padded input ids.
    pub ids: Tensor,
    /// The unpadded input rows (for the mask).
    pub inputs: Vec<Vec<u32>>,
    pub labels: Vec<Vec<u32>>,
}

/// Decoder inputs and labels for targets: `<s> y1 .. yn` and `y1 .. yn </s>` (targets end in
/// `</s>` already), padded.
pub fn teacher_forcing(targets: &[Vec<u32>], device: &Device) -> CandleResult<TeacherForcing> {
    let inputs: Vec<Vec<u32>> = targets
        .iter()
        .map(|t| {
            let mut v = vec![super::vocab::BOS];
            v.extend_from_slice(&t[..t.len().saturating_sub(1)]);
            v
        })
        .collect();
    let ids = pad_tokens(&inputs, PAD, device)?;
    Ok(TeacherForcing {
        ids,
        inputs,
        labels: targets.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_reads_the_first_words_of_a_long_subtitle() {
        let max = crate::limits::MODEL_WORDS;
        let words: Vec<String> = (0..max + 10).map(|i| format!("w{i}")).collect();
        let text = format!("  {}\n", words.join(" \t"));
        let read = model_text(&text);
        assert_eq!(read.split_whitespace().count(), max);
        assert!(read.ends_with(&format!("w{}", max - 1)));
        assert_eq!(words_past_model(&text), 10);
        assert_eq!(model_text("take the bowl"), "take the bowl");
        assert_eq!(words_past_model("take the bowl"), 0);
    }

    #[test]
    fn references_outside_the_models_classes_are_refused_for_training_and_kept_for_scoring() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("clips.jsonl");
        std::fs::write(
            &path,
            "{\"id\": \"a\", \"video_id\": \"v\", \"start_secs\": 0, \"end_secs\": 1, \"subtitle\": \"take the forks\", \"actions\": \"take cutlery\", \"domain\": \"epic\"}\n\
             {\"id\": \"b\", \"video_id\": \"v\", \"start_secs\": 1, \"end_secs\": 2, \"subtitle\": \"take a bowl\", \"actions\": \"take bowl\", \"domain\": \"epic\"}\n",
        )
        .unwrap();
        let vocab = Vocabulary::epic100();
        // A model of the kitchen list's classes: it has no `cutlery`.
        let actions = ActionVocab::from_vocabulary(&Vocabulary::kitchen());
        let err = load_examples(&path, &vocab, &actions)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("clips.jsonl") && err.contains("lacks"),
            "{err}"
        );
        let (examples, outside) = load_examples_to_score(&path, &vocab, &actions).unwrap();
        assert_eq!((examples.len(), outside), (2, 1));
        assert_eq!(examples[0].action_text.as_deref(), Some("take cutlery"));
        assert!(examples[0].actions.is_none() && examples[1].actions.is_some());
        // Every class is the model's own with the full vocabulary.
        let all = ActionVocab::from_vocabulary(&vocab);
        assert_eq!(load_examples_to_score(&path, &vocab, &all).unwrap().1, 0);
    }
}
