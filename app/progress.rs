//! Progress of long commands. On a terminal: a bar with the rate and the time left
//! (indicatif). Otherwise (a batch scheduler's log, a pipe, CI): plain lines on stderr, one
//! per item (epoch, video, clip) when there are few, else one per 5 % and at least one a
//! minute, each with the time spent and the time left (nothing for a job done within its
//! first second). `sous -q` turns both off.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use indicatif::{HumanDuration, ProgressBar, ProgressDrawTarget, ProgressStyle};

static ENABLED: AtomicBool = AtomicBool::new(true);

/// Turns progress off (`sous -q`) or on for the whole process.
pub fn set_enabled(on: bool) {
    ENABLED.store(on, Ordering::Relaxed);
}

/// With at most this many items, every item gets its own line off a terminal.
const EVERY_ITEM: u64 = 100;
/// Off a terminal, a line at least this often.
const AT_LEAST_EVERY: Duration = Duration::from_secs(60);
/// Off a terminal, nothing for a job's first second: one that is done by then needs no log.
const QUIET_START: Duration = Duration::from_secs(1);

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Display {
    Bar,
    Lines,
    Hidden,
}

impl Display {
    /// A bar on a terminal's stderr, lines elsewhere, nothing under `sous -q`.
    pub fn detect() -> Self {
        if !ENABLED.load(Ordering::Relaxed) {
            Display::Hidden
        } else if std::io::stderr().is_terminal() {
            Display::Bar
        } else {
            Display::Lines
        }
    }
}

struct Lines {
    started: Instant,
    /// When the last line was written, and at which position.
    last: Mutex<(Instant, u64)>,
}

/// The progress of one job of `len` items.
pub struct Progress {
    label: String,
    /// What the items are (`frames`), after the count in log lines.
    unit: String,
    len: AtomicU64,
    bar: ProgressBar,
    lines: Option<Lines>,
    message: Mutex<String>,
}

impl Progress {
    /// Progress of `len` items called `unit` (e.g. "frames"), shown as [`Display::detect`] says.
    pub fn new(label: impl Into<String>, len: u64, unit: &str) -> Self {
        Self::with_display(label, len, unit, Display::detect())
    }

    pub fn with_display(label: impl Into<String>, len: u64, unit: &str, display: Display) -> Self {
        let label = label.into();
        let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::hidden());
        if display == Display::Bar {
            bar.set_draw_target(ProgressDrawTarget::stderr());
            bar.set_style(
                ProgressStyle::with_template(&format!(
                    "{{prefix}} [{{bar:30}}] {{pos}}/{{len}} {unit} {{msg}} ({{elapsed}}, ETA {{eta}})"
                ))
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            bar.set_prefix(label.clone());
        }
        let now = Instant::now();
        Self {
            label,
            unit: unit.to_string(),
            len: AtomicU64::new(len),
            bar,
            lines: (display == Display::Lines).then(|| Lines {
                started: now,
                last: Mutex::new((now, 0)),
            }),
            message: Mutex::new(String::new()),
        }
    }

    /// No output at all (library callers, tests).
    pub fn hidden() -> Self {
        Self::with_display("", 0, "", Display::Hidden)
    }

    /// A note shown beside the count (e.g. the loss so far).
    pub fn set_message(&self, msg: impl Into<String>) {
        let msg = msg.into();
        self.bar.set_message(msg.clone());
        if let Ok(mut m) = self.message.lock() {
            *m = msg;
        }
    }

    /// The number of items, once it is known.
    pub fn set_length(&self, len: u64) {
        self.len.store(len, Ordering::Relaxed);
        self.bar.set_length(len);
    }

    /// `n` more items done.
    pub fn inc(&self, n: u64) {
        self.bar.inc(n);
        let Some(lines) = &self.lines else { return };
        if lines.started.elapsed() < QUIET_START {
            return;
        }
        let pos = self.bar.position();
        let len = self.len.load(Ordering::Relaxed);
        let Ok(mut last) = lines.last.lock() else {
            return;
        };
        let step = if len <= EVERY_ITEM {
            1
        } else {
            (len / 20).max(1)
        };
        let due = pos >= len || pos / step > last.1 / step || last.0.elapsed() >= AT_LEAST_EVERY;
        if pos > last.1 && due {
            *last = (Instant::now(), pos);
            drop(last);
            eprintln!("{}", self.line(pos, lines.started.elapsed()));
        }
    }

    /// The log line for `pos` items done after `elapsed`.
    fn line(&self, pos: u64, elapsed: Duration) -> String {
        let len = self.len.load(Ordering::Relaxed);
        let mut s = format!("{} {pos}/{len}", self.label);
        if !self.unit.is_empty() {
            s.push(' ');
            s.push_str(&self.unit);
        }
        if let Ok(m) = self.message.lock()
            && !m.is_empty()
        {
            s.push_str(&format!(" {m}"));
        }
        s.push_str(&format!(", {} spent", HumanDuration(elapsed)));
        if pos > 0 && pos < len {
            let left = elapsed.mul_f64((len - pos) as f64 / pos as f64);
            s.push_str(&format!(", about {} left", HumanDuration(left)));
        }
        s
    }

    /// A line of its own (e.g. an epoch's scores): above the bar on a terminal, a log line
    /// elsewhere, nothing when hidden.
    pub fn println(&self, line: impl AsRef<str>) {
        if self.lines.is_some() {
            eprintln!("{}", line.as_ref());
        } else if !self.bar.is_hidden() {
            self.bar.println(line.as_ref());
        }
    }

    /// Clears the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// The process's peak resident memory in MB (Linux), if known: what a benchmark reports
/// beside its times.
pub fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_say_how_far_how_long_and_how_long_is_left() {
        let p = Progress::with_display("training", 4, "epochs", Display::Lines);
        p.set_message("loss 1.25");
        assert_eq!(
            p.line(1, Duration::from_secs(30)),
            "training 1/4 epochs loss 1.25, 30 seconds spent, about 2 minutes left"
        );
        assert_eq!(
            p.line(4, Duration::from_secs(120)),
            "training 4/4 epochs loss 1.25, 2 minutes spent"
        );
    }

    #[test]
    fn hidden_progress_counts_and_prints_nothing() {
        let p = Progress::hidden();
        p.inc(3);
        p.println("nothing");
        assert!(p.lines.is_none());
        assert_eq!(p.bar.position(), 3);
    }
}
