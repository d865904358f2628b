//! Reading metric files: one sequence per line, line i aligned across files.

use std::path::{Path, PathBuf};

use crate::fsutil::{FileError, read_text};
use crate::steps::{StepError, Vocabulary, format_class_steps, parse_steps};

/// A hypothesis or reference file that cannot be scored.
#[derive(Debug, thiserror::Error)]
pub enum MetricsInputError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: line {line}: empty line (every line must hold a sequence)", path.display())]
    EmptyLine { path: PathBuf, line: usize },
    #[error("{}: line {line}: {source}", path.display())]
    Step {
        path: PathBuf,
        line: usize,
        #[source]
        source: Box<StepError>,
    },
    #[error("{}: has {found} lines but {} has {expected}; line i of every file must belong together", path.display(), hyp.display())]
    LineCount {
        path: PathBuf,
        found: usize,
        hyp: PathBuf,
        expected: usize,
    },
    #[error("{}: the file has no lines", path.display())]
    Empty { path: PathBuf },
    #[error("{}: line {line}: {chars} characters, more than a line may have ({max}); one caption or action sequence a line", path.display())]
    LongLine {
        path: PathBuf,
        line: usize,
        chars: usize,
        max: usize,
    },
}

fn read_lines(path: &Path, vocab: Option<&Vocabulary>) -> Result<Vec<String>, MetricsInputError> {
    let text = read_text(path, crate::limits::DATA)?;
    let lines: Vec<&str> = text.lines().collect();
    if lines.is_empty() {
        return Err(MetricsInputError::Empty {
            path: path.to_path_buf(),
        });
    }
    lines
        .iter()
        .enumerate()
        .map(|(i, line)| {
            let line_no = i + 1;
            if line.trim().is_empty() {
                return Err(MetricsInputError::EmptyLine {
                    path: path.to_path_buf(),
                    line: line_no,
                });
            }
            // Scoring aligns every pair of words of a line: its length is bounded first.
            let max = crate::limits::TEXT_CHARS;
            let chars = line.chars().count();
            if chars > max {
                return Err(MetricsInputError::LongLine {
                    path: path.to_path_buf(),
                    line: line_no,
                    chars,
                    max,
                });
            }
            match vocab {
                None => Ok(line.trim().to_string()),
                Some(vocab) => parse_steps(line, vocab)
                    .map(|steps| format_class_steps(&steps))
                    .map_err(|source| MetricsInputError::Step {
                        path: path.to_path_buf(),
                        line: line_no,
                        source: Box::new(source),
                    }),
            }
        })
        .collect()
}

/// Reads a hypothesis file and its reference files. With a vocabulary, every line is an
/// action sequence checked against it and rewritten with class keys (`pick-up` -> take);
/// without one, lines are free text (captions).
pub fn read_corpus(
    hyp: &Path,
    refs: &[PathBuf],
    vocab: Option<&Vocabulary>,
) -> Result<(Vec<String>, Vec<Vec<String>>), MetricsInputError> {
    let hyps = read_lines(hyp, vocab)?;
    let mut per_line: Vec<Vec<String>> = vec![Vec::with_capacity(refs.len()); hyps.len()];
    for path in refs {
        let lines = read_lines(path, vocab)?;
        if lines.len() != hyps.len() {
            return Err(MetricsInputError::LineCount {
                path: path.clone(),
                found: lines.len(),
                hyp: hyp.to_path_buf(),
                expected: hyps.len(),
            });
        }
        for (slot, line) in per_line.iter_mut().zip(lines) {
            slot.push(line);
        }
    }
    Ok((hyps, per_line))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_files_name_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let write = |name: &str, text: &str| {
            let p = dir.path().join(name);
            std::fs::write(&p, text).unwrap();
            p
        };
        let vocab = Vocabulary::epic100();
        let hyp = write("hyp.txt", "take bowl\npick-up cup, pour milk cup\n");
        let good = write("ref.txt", "take bowl\ntake cup\n");
        let (hyps, refs) = read_corpus(&hyp, std::slice::from_ref(&good), Some(&vocab)).unwrap();
        assert_eq!(hyps[1], "take cup, pour milk cup");
        assert_eq!(refs[1], vec!["take cup".to_string()]);
        let cases = [
            (write("r1.txt", "take bowl\n"), "r1.txt: has 1 lines but"),
            (
                write("r2.txt", "take bowl\n\n"),
                "r2.txt: line 2: empty line",
            ),
            (
                write("r3.txt", "take bowl\ntake bowel\n"),
                "r3.txt: line 2: step 1 'take bowel': unknown noun",
            ),
            (write("r4.txt", ""), "r4.txt: the file has no lines"),
            (dir.path().join("missing.txt"), "missing.txt: cannot read"),
        ];
        for (path, expected) in cases {
            let err = read_corpus(&hyp, &[good.clone(), path], Some(&vocab))
                .unwrap_err()
                .to_string();
            assert!(err.contains(expected), "{err} should contain {expected}");
        }
        // Free text is not checked against the vocabulary.
        let caption = write("c.txt", "Take the bowel.\nPour.\n");
        assert!(read_corpus(&caption, std::slice::from_ref(&caption), None).is_ok());
    }
}
