//! Model configurations: the paper's widths and the small and tiny ones (model-spec.md).

use serde::{Deserialize, Serialize};

/// Every width of the model, and its vocabulary sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// `paper`, `small`, `tiny` or a user's name.
    pub name: String,
    /// The audio and visual stream width (d_A = d_V).
    pub d_av: usize,
    /// The inner width of every attention in E and in the decoders.
    pub d_att: usize,
    pub d_ff_av: usize,
    /// The text stream width; its self-attention's inner width too.
    pub d_t: usize,
    pub d_ff_t: usize,
    /// The decoders' width.
    pub d_c: usize,
    pub d_ff_c: usize,
    /// The semantic classifier's embedding and hidden widths.
    pub d_s: usize,
    pub h_s: usize,
    pub heads: usize,
    pub layers: usize,
    pub dropout: f32,
    /// Raw feature widths; a stream is projected when its width differs from the model's.
    pub visual_in: usize,
    pub audio_in: usize,
    /// The width of precomputed text vectors, or `None` for a learned table over `v_txt` words.
    pub text_in: Option<usize>,
    /// With a learned table: each subtitle word also carries the embeddings of the verb and
    /// noun classes the step vocabulary's instance lists give it (`grab` -> take), so words
    /// never seen in training still say which class they name. Those embeddings are the
    /// action generator's rows (tied), so it needs `d_t == d_c`.
    #[serde(default)]
    pub text_lexicon: bool,
    /// With `text_lexicon`: the action decoder may also copy a class a subtitle word names
    /// (a pointer-generator head, See et al. 2017; not in the paper): a gate mixes the
    /// generator's distribution with an attention over the words that name a class. Without
    /// it a rare noun of the narration is often replaced by a frequent one.
    #[serde(default)]
    pub copy_lexicon: bool,
    /// With a learned word table: each subtitle word also carries the embedding of its
    /// clause's index (clauses end at commas and sentence ends) and each action token that
    /// of its step's index, from one table, so that the action decoder finds the words of
    /// the step it writes (an EPIC clip's narrations are one clause a step). Not in the
    /// paper; needs `d_t == d_c`.
    #[serde(default)]
    pub clause_positions: bool,
    /// With `clause_positions`: where a subtitle's clauses end (at punctuation, or where the
    /// step vocabulary reads a new step's verb, for speech whose commas fall anywhere).
    #[serde(default, skip_serializing_if = "ClauseSplit::is_punctuation")]
    pub clause_split: ClauseSplit,
    /// A layer norm on the audio and visual encoder outputs (not in BMT, whose stacks end
    /// without one). Without it the bi-modal cross-attention's un-normalised sums grow until
    /// they drown the decoder's own tokens and the subtitles in the bridge's layer norm, and
    /// small models trained on little data learn nothing from either (docs/results.md).
    #[serde(default)]
    pub memory_norm: bool,
    /// With a learned word table: the width of a pretrained sentence encoder's per-word
    /// states (all-MiniLM-L6-v2: 384), projected and added to each subtitle word's
    /// embedding, so the word is also read in its sentence's context. The encoder is frozen
    /// and lives beside the model (`features::minilm`); not in the paper.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub text_states: Option<usize>,
    pub v_act: usize,
    pub v_cap: usize,
    pub v_txt: usize,
    /// The most tokens a decoder writes.
    pub max_len: usize,
    /// Label smoothing of the cross-entropy (BMT's 0.7).
    pub label_smoothing: f32,
}

/// Where the clauses of `clause_positions` end.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClauseSplit {
    /// At commas, semicolons, `!`, `?`, line breaks and sentence ends: EPIC clips, whose
    /// narrations are joined with `, ` (one clause a step).
    #[default]
    Punctuation,
    /// Where a word names a verb once the clause has named a verb and a noun
    /// (`Lexicon::step_indices`); punctuation is not read.
    Verbs,
}

impl ClauseSplit {
    fn is_punctuation(&self) -> bool {
        *self == ClauseSplit::Punctuation
    }
}

impl ModelConfig {
    /// A preset by name, for given input widths and vocabulary sizes.
    pub fn preset(name: &str) -> Option<Self> {
        let (d_av, d_att, d_ff_av, d_t, d_ff_t, d_c, d_ff_c, d_s) = match name {
            "paper" => (768, 768, 3072, 300, 1200, 300, 1200, 300),
            "small" => (256, 256, 1024, 128, 512, 128, 512, 128),
            "tiny" => (64, 64, 256, 32, 128, 32, 128, 32),
            _ => return None,
        };
        Some(Self {
            name: name.into(),
            d_av,
            d_att,
            d_ff_av,
            d_t,
            d_ff_t,
            d_c,
            d_ff_c,
            d_s,
            h_s: d_s,
            heads: 4,
            layers: 2,
            dropout: 0.1,
            visual_in: 1024,
            audio_in: 768,
            text_in: Some(300),
            text_lexicon: false,
            copy_lexicon: false,
            clause_positions: false,
            clause_split: ClauseSplit::Punctuation,
            memory_norm: false,
            text_states: None,
            v_act: 402,
            v_cap: 5000,
            v_txt: 5000,
            max_len: 30,
            label_smoothing: 0.7,
        })
    }

    /// Checks that the widths fit together.
    pub fn check(&self) -> Result<(), String> {
        for (what, v) in [
            ("d_av", self.d_av),
            ("d_att", self.d_att),
            ("d_t", self.d_t),
            ("d_c", self.d_c),
            ("heads", self.heads),
            ("layers", self.layers),
            ("visual_in", self.visual_in),
            ("audio_in", self.audio_in),
            ("v_act", self.v_act),
            ("v_cap", self.v_cap),
            ("max_len", self.max_len),
        ] {
            if v == 0 {
                return Err(format!("{what} must be at least 1"));
            }
        }
        // Sizes are bounded before anything is built from them (a hostile or mistyped
        // configuration would otherwise ask for gigabytes).
        let width = crate::limits::MODEL_WIDTH;
        for (what, v) in [
            ("d_av", self.d_av),
            ("d_att", self.d_att),
            ("d_ff_av", self.d_ff_av),
            ("d_t", self.d_t),
            ("d_ff_t", self.d_ff_t),
            ("d_c", self.d_c),
            ("d_ff_c", self.d_ff_c),
            ("d_s", self.d_s),
            ("h_s", self.h_s),
            ("heads", self.heads),
            ("layers", self.layers),
            ("visual_in", self.visual_in),
            ("audio_in", self.audio_in),
            ("text_in", self.text_in.unwrap_or(1)),
            ("max_len", self.max_len),
        ] {
            if v > width {
                return Err(format!(
                    "{what} is {v}, more than any model sous builds may have ({width})"
                ));
            }
        }
        let vocab = crate::limits::MODEL_VOCAB;
        for (what, v) in [
            ("v_act", self.v_act),
            ("v_cap", self.v_cap),
            ("v_txt", self.v_txt),
        ] {
            if v > vocab {
                return Err(format!(
                    "{what} is {v}, more tokens than a vocabulary may have ({vocab})"
                ));
            }
        }
        if !self.d_att.is_multiple_of(self.heads) || !self.d_t.is_multiple_of(self.heads) {
            return Err(format!(
                "d_att ({}) and d_t ({}) must divide into {} heads",
                self.d_att, self.d_t, self.heads
            ));
        }
        if self.text_lexicon && (self.text_in.is_some() || self.d_t != self.d_c) {
            return Err(format!(
                "text_lexicon needs a learned word table and d_t = d_c (here {} and {})",
                self.d_t, self.d_c
            ));
        }
        if self.clause_positions && (self.text_in.is_some() || self.d_t != self.d_c) {
            return Err(format!(
                "clause_positions needs a learned word table and d_t = d_c (here {} and {})",
                self.d_t, self.d_c
            ));
        }
        if self.clause_positions && self.clause_split == ClauseSplit::Verbs && !self.text_lexicon {
            return Err(
                "clause_split \"verbs\" needs text_lexicon (the verbs the words name)".into(),
            );
        }
        if self.copy_lexicon && !self.text_lexicon {
            return Err("copy_lexicon needs text_lexicon (the classes the words name)".into());
        }
        if !(0.0..1.0).contains(&self.dropout) || !(0.0..1.0).contains(&self.label_smoothing) {
            return Err("dropout and label_smoothing must be in [0, 1)".into());
        }
        Ok(())
    }
}
