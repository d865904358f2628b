//! Scoring METEOR with the official METEOR 1.5 jar, as coco-caption runs it
//! (`java -jar meteor-1.5.jar - - -stdio -l en -norm`), for users who have the jar.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The jar could not be run or answered something unexpected.
#[derive(Debug, thiserror::Error)]
pub enum JarError {
    #[error("{}: cannot start java for the METEOR jar: {source} (is a Java runtime installed?)", jar.display())]
    Start {
        jar: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: the METEOR jar failed: {message}", jar.display())]
    Protocol { jar: PathBuf, message: String },
}

/// A running METEOR 1.5 process in `-stdio` mode.
pub struct MeteorJar {
    jar: PathBuf,
    child: Child,
    stdin: std::process::ChildStdin,
    stdout: BufReader<std::process::ChildStdout>,
}

impl MeteorJar {
    /// Starts `java -Xmx2G -jar JAR - - -stdio -l en -norm` in the jar's folder (where it
    /// finds `data/paraphrase-en.gz`).
    pub fn start(jar: &Path) -> Result<Self, JarError> {
        Self::start_with_args(jar, &[])
    }

    /// Starts the jar with extra arguments after coco-caption's, e.g. `["-m", "exact stem"]`.
    pub fn start_with_args(jar: &Path, extra: &[&str]) -> Result<Self, JarError> {
        if !jar.is_file() {
            return Err(JarError::Start {
                jar: jar.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
            });
        }
        let dir = jar
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let jar_name = jar
            .file_name()
            .map(PathBuf::from)
            .unwrap_or_else(|| jar.to_path_buf());
        let mut child = Command::new("java")
            .args(["-Xmx2G", "-jar"])
            .arg(&jar_name)
            .args(["-", "-", "-stdio", "-l", "en", "-norm"])
            .args(extra)
            .current_dir(dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|source| JarError::Start {
                jar: jar.to_path_buf(),
                source,
            })?;
        let stdin = child.stdin.take().ok_or_else(|| JarError::Protocol {
            jar: jar.to_path_buf(),
            message: "no stdin".into(),
        })?;
        let stdout = BufReader::new(child.stdout.take().ok_or_else(|| JarError::Protocol {
            jar: jar.to_path_buf(),
            message: "no stdout".into(),
        })?);
        Ok(Self {
            jar: jar.to_path_buf(),
            child,
            stdin,
            stdout,
        })
    }

    fn protocol(&self, message: impl Into<String>) -> JarError {
        JarError::Protocol {
            jar: self.jar.clone(),
            message: message.into(),
        }
    }

    fn send(&mut self, line: &str) -> Result<(), JarError> {
        writeln!(self.stdin, "{line}")
            .and_then(|()| self.stdin.flush())
            .map_err(|e| self.protocol(format!("cannot write to the jar: {e}")))
    }

    fn receive(&mut self) -> Result<String, JarError> {
        let mut line = String::new();
        let n = self
            .stdout
            .read_line(&mut line)
            .map_err(|e| self.protocol(format!("cannot read from the jar: {e}")))?;
        if n == 0 {
            return Err(self.protocol("the jar exited early (out of memory, or not METEOR 1.5?)"));
        }
        Ok(line.trim().to_string())
    }

    /// The jar's statistics line for one hypothesis and its references (tokenised text).
    pub fn stats(&mut self, hyp: &str, refs: &[&str]) -> Result<String, JarError> {
        let clean = |s: &str| s.replace("|||", "").replace("  ", " ");
        let refs: Vec<String> = refs.iter().map(|r| clean(r)).collect();
        self.send(&format!(
            "SCORE ||| {} ||| {}",
            refs.join(" ||| "),
            clean(hyp)
        ))?;
        self.receive()
    }

    /// Scores a corpus as coco-caption does: per-segment scores and the pooled corpus score.
    pub fn score(
        &mut self,
        hyps: &[String],
        refs: &[Vec<String>],
    ) -> Result<(f64, Vec<f64>), JarError> {
        let mut eval = String::from("EVAL");
        for (hyp, refs) in hyps.iter().zip(refs) {
            let refs: Vec<&str> = refs.iter().map(String::as_str).collect();
            let stats = self.stats(hyp, &refs)?;
            eval.push_str(" ||| ");
            eval.push_str(&stats);
        }
        self.send(&eval)?;
        let parse = |this: &mut Self| -> Result<f64, JarError> {
            let line = this.receive()?;
            line.parse::<f64>()
                .map_err(|_| this.protocol(format!("expected a score, got '{line}'")))
        };
        let mut segments = Vec::with_capacity(hyps.len());
        for _ in 0..hyps.len() {
            segments.push(parse(self)?);
        }
        let corpus = parse(self)?;
        Ok((corpus, segments))
    }
}

impl Drop for MeteorJar {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
