use std::path::PathBuf;

use clap::Args;

use super::print_json;
use super::vocab::VocabArgs;
use crate::metrics::jar::MeteorJar;
use crate::metrics::{Meteor, read_corpus, score_corpus, tokenize_line};

#[derive(Debug, Args)]
#[command(
    after_help = "Files hold one sequence per line; line i of every file belongs together.\n\
By default lines are action sequences (`take bowl, pour milk bowl`) checked against the\n\
vocabulary and scored with class keys; --captions scores free text.\n\n\
Examples:\n  sous metrics --hyp hyp.txt --ref ref.txt --json\n  \
sous metrics --hyp captions.txt --ref ref1.txt --ref ref2.txt --captions"
)]
pub struct MetricsArgs {
    /// The hypotheses, one per line.
    #[arg(long)]
    hyp: PathBuf,
    /// A reference file (repeat for several references per line).
    #[arg(long = "ref", required = true)]
    refs: Vec<PathBuf>,
    /// Score free text: no vocabulary check.
    #[arg(long)]
    captions: bool,
    #[command(flatten)]
    vocab: VocabArgs,
    /// Score METEOR with the official METEOR 1.5 jar (needs Java) instead of the built-in
    /// scorer, e.g. the meteor-1.5.jar that pycocoevalcap ships.
    #[arg(long, value_name = "PATH")]
    meteor_jar: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: MetricsArgs) -> anyhow::Result<()> {
    let vocab = if args.captions {
        None
    } else {
        Some(args.vocab.load()?)
    };
    let (hyps, refs) = read_corpus(&args.hyp, &args.refs, vocab.as_ref())?;
    let meteor = Meteor::english();
    let mut scores = score_corpus(&meteor, &hyps, &refs);
    if let Some(jar) = &args.meteor_jar {
        let tok_hyps: Vec<String> = hyps.iter().map(|h| tokenize_line(h)).collect();
        let tok_refs: Vec<Vec<String>> = refs
            .iter()
            .map(|rs| rs.iter().map(|r| tokenize_line(r)).collect())
            .collect();
        let (corpus, _) = MeteorJar::start(jar)?.score(&tok_hyps, &tok_refs)?;
        scores.meteor = corpus;
    }
    if args.json {
        return print_json(&scores);
    }
    println!("n            {}", scores.n);
    println!("BLEU-1       {:.4}", scores.bleu1);
    println!("BLEU-2       {:.4}", scores.bleu2);
    println!(
        "METEOR       {:.4}{}",
        scores.meteor,
        if args.meteor_jar.is_some() {
            " (official jar)"
        } else {
            ""
        }
    );
    println!("WER          {:.4}", scores.wer);
    println!("action error {:.4}", scores.action_error);
    println!("task success {:.4}", scores.task_success);
    Ok(())
}
