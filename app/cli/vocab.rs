use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use serde::Serialize;

use super::print_json;
use crate::steps::{MatchVia, Vocabulary, WordKind};

#[derive(Debug, Subcommand)]
pub enum VocabCommand {
    /// Count the verb and noun classes, synonyms and categories.
    #[command(
        after_help = "Example:\n  sous vocab stats --epic-dir EPIC-KITCHENS/annotations --json"
    )]
    Stats {
        #[command(flatten)]
        source: VocabArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Find the class of a word: a class key, an id or any synonym (`pick-up` -> take).
    #[command(
        after_help = "Examples:\n  sous vocab lookup pick-up\n  sous vocab lookup 12 --kind noun --epic-dir EPIC-KITCHENS/annotations --json"
    )]
    Lookup {
        /// The word, key or numeric id.
        word: String,
        /// Only look among verbs or nouns.
        #[arg(long, value_enum)]
        kind: Option<KindArg>,
        #[command(flatten)]
        source: VocabArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

/// Where the vocabulary comes from.
#[derive(Debug, Args)]
pub struct VocabArgs {
    /// Another copy of the EPIC-KITCHENS-100 class lists: a folder with
    /// EPIC_100_verb_classes.csv and EPIC_100_noun_classes.csv. Default: the lists sous ships
    /// (assets/vocab/epic100: 97 verbs, 300 nouns).
    #[arg(long, value_name = "DIR", env = crate::steps::EPIC_DIR_ENV)]
    pub epic_dir: Option<PathBuf>,
}

impl VocabArgs {
    pub fn load(&self) -> anyhow::Result<Vocabulary> {
        Ok(Vocabulary::load_or_default(self.epic_dir.as_deref())?)
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum KindArg {
    Verb,
    Noun,
}

impl From<KindArg> for WordKind {
    fn from(k: KindArg) -> Self {
        match k {
            KindArg::Verb => WordKind::Verb,
            KindArg::Noun => WordKind::Noun,
        }
    }
}

#[derive(Serialize)]
struct Stats {
    source: String,
    verbs: usize,
    nouns: usize,
    verb_instances: usize,
    noun_instances: usize,
    verb_categories: BTreeMap<String, usize>,
    noun_categories: BTreeMap<String, usize>,
}

#[derive(Serialize)]
struct LookupOut {
    kind: WordKind,
    id: u32,
    key: String,
    category: String,
    via: MatchVia,
    /// Other classes the word names (a word can be both a verb and a noun).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    also: Vec<LookupOut>,
}

pub fn run(cmd: VocabCommand) -> anyhow::Result<()> {
    match cmd {
        VocabCommand::Stats { source, json } => {
            let vocab = source.load()?;
            let stats = Stats {
                source: vocab.source().to_string(),
                verbs: vocab.verbs().len(),
                nouns: vocab.nouns().len(),
                verb_instances: vocab.verbs().instance_count(),
                noun_instances: vocab.nouns().instance_count(),
                verb_categories: vocab.verbs().category_counts(),
                noun_categories: vocab.nouns().category_counts(),
            };
            if json {
                return print_json(&stats);
            }
            println!("vocabulary: {}", stats.source);
            println!(
                "verbs: {} classes, {} synonyms",
                stats.verbs, stats.verb_instances
            );
            for (cat, n) in &stats.verb_categories {
                println!("  {cat}: {n}");
            }
            println!(
                "nouns: {} classes, {} synonyms",
                stats.nouns, stats.noun_instances
            );
            for (cat, n) in &stats.noun_categories {
                println!("  {cat}: {n}");
            }
            Ok(())
        }
        VocabCommand::Lookup {
            word,
            kind,
            source,
            json,
        } => {
            let vocab = source.load()?;
            let found = vocab.lookup(&word, kind.map(Into::into))?;
            let mut outs = found.iter().map(|m| LookupOut {
                kind: m.kind,
                id: m.class.id,
                key: m.class.key.clone(),
                category: m.class.category.clone(),
                via: m.via,
                also: Vec::new(),
            });
            let Some(mut first) = outs.next() else {
                anyhow::bail!("'{word}' is not in the vocabulary");
            };
            first.also = outs.collect();
            if json {
                return print_json(&first);
            }
            for m in std::iter::once(&first).chain(first.also.iter()) {
                println!("{} {} (id {}, {})", m.kind, m.key, m.id, m.category);
            }
            Ok(())
        }
    }
}
