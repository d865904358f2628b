//! Work off the UI thread: one type for every background job of the studio (generating,
//! fine-tuning, speech to text, the preview's planning and simulation, decoding sound).
//!
//! A job runs a closure on a named thread. The closure sends messages through its
//! [`Handle`], reports progress and checks for cancellation; the session polls the job
//! between frames (or waits for it, in tests and screenshots). A closure that panics, or a
//! thread that cannot be started, ends the job with [`Event::Lost`] and the reason, which
//! the session shows as a message.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, TryRecvError, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Whether polling waits for the job.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wait {
    /// Take what has arrived and return at once.
    No,
    /// Block until the job has ended.
    UntilDone,
}

/// What a job reported.
#[derive(Debug)]
pub enum Event<M> {
    /// A message the closure sent.
    Message(M),
    /// The closure returned: the job is over.
    Done,
    /// The job ended without returning: it panicked or could not start (the reason).
    Lost(String),
}

/// Done units of work, of how many, and what is being done.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Progress {
    pub done: usize,
    pub total: usize,
    pub what: String,
}

impl Progress {
    /// The share done, 0 when the total is not known.
    pub fn fraction(&self) -> f32 {
        if self.total == 0 {
            0.0
        } else {
            (self.done as f32 / self.total as f32).min(1.0)
        }
    }
}

enum Wire<M> {
    Message(M),
    Done,
    Lost(String),
}

/// The closure's side of a job.
pub struct Handle<M> {
    tx: Sender<Wire<M>>,
    cancel: Arc<AtomicBool>,
    progress: Arc<Mutex<Progress>>,
}

impl<M> Handle<M> {
    /// Sends a message; false when nobody listens any more (the job was dropped), so the
    /// closure can stop.
    pub fn send(&self, message: M) -> bool {
        self.tx.send(Wire::Message(message)).is_ok()
    }

    /// Whether the job was asked to stop.
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// The flag [`Job::cancel`] sets, for work that checks it on its own (Whisper between
    /// its windows).
    pub fn cancel_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.cancel)
    }

    pub fn progress(&self, done: usize, total: usize, what: impl Into<String>) {
        if let Ok(mut p) = self.progress.lock() {
            *p = Progress {
                done,
                total,
                what: what.into(),
            };
        }
    }
}

/// A running (or finished) background job that sends messages of type `M`.
pub struct Job<M> {
    name: &'static str,
    rx: Receiver<Wire<M>>,
    cancel: Arc<AtomicBool>,
    progress: Arc<Mutex<Progress>>,
    ended: bool,
}

impl<M: Send + 'static> Job<M> {
    /// Runs `work` on a thread named `name`.
    pub fn spawn(name: &'static str, work: impl FnOnce(&Handle<M>) + Send + 'static) -> Self {
        let (tx, rx) = channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let progress = Arc::new(Mutex::new(Progress::default()));
        let handle = Handle {
            tx: tx.clone(),
            cancel: Arc::clone(&cancel),
            progress: Arc::clone(&progress),
        };
        let spawned = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                let end = match catch_unwind(AssertUnwindSafe(|| work(&handle))) {
                    Ok(()) => Wire::Done,
                    Err(panic) => Wire::Lost(format!(
                        "{name} stopped unexpectedly: {}",
                        panic_text(panic.as_ref())
                    )),
                };
                let _ = handle.tx.send(end);
            });
        if let Err(e) = spawned {
            let _ = tx.send(Wire::Lost(format!("cannot start {name}: {e}")));
        }
        Self {
            name,
            rx,
            cancel,
            progress,
            ended: false,
        }
    }
}

impl<M> Job<M> {
    /// Asks the job to stop (it stops at its next check).
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// The progress the job last reported.
    pub fn progress(&self) -> Progress {
        self.progress.lock().map(|p| p.clone()).unwrap_or_default()
    }

    /// Whether the job has ended and every event has been taken.
    pub fn has_ended(&self) -> bool {
        self.ended
    }

    /// The events since the last call; with [`Wait::UntilDone`], every event up to the end.
    /// The last event of a job is always `Done` or `Lost`.
    pub fn poll(&mut self, wait: Wait) -> Vec<Event<M>> {
        let mut out = Vec::new();
        while !self.ended {
            let wire = match wait {
                Wait::No => match self.rx.try_recv() {
                    Ok(w) => w,
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => Wire::Lost(self.lost()),
                },
                Wait::UntilDone => match self.rx.recv_timeout(Duration::from_secs(3600)) {
                    Ok(w) => w,
                    Err(RecvTimeoutError::Timeout) => {
                        Wire::Lost(format!("{} did not end within an hour", self.name))
                    }
                    Err(RecvTimeoutError::Disconnected) => Wire::Lost(self.lost()),
                },
            };
            out.push(match wire {
                Wire::Message(m) => Event::Message(m),
                Wire::Done => {
                    self.ended = true;
                    Event::Done
                }
                Wire::Lost(why) => {
                    self.ended = true;
                    Event::Lost(why)
                }
            });
        }
        out
    }

    fn lost(&self) -> String {
        format!("{} stopped unexpectedly", self.name)
    }
}

impl<M> Drop for Job<M> {
    /// A job nobody waits for any more is asked to stop.
    fn drop(&mut self) {
        self.cancel();
    }
}

fn panic_text(panic: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = panic.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = panic.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn messages<M>(events: Vec<Event<M>>) -> (Vec<M>, Option<Result<(), String>>) {
        let mut ms = Vec::new();
        let mut end = None;
        for e in events {
            match e {
                Event::Message(m) => ms.push(m),
                Event::Done => end = Some(Ok(())),
                Event::Lost(why) => end = Some(Err(why)),
            }
        }
        (ms, end)
    }

    #[test]
    fn a_job_sends_its_messages_then_ends() {
        let mut job = Job::spawn("counting", |h: &Handle<u32>| {
            for i in 0..3 {
                h.progress(i, 3, "counting");
                h.send(i as u32);
            }
        });
        let (ms, end) = messages(job.poll(Wait::UntilDone));
        assert_eq!(ms, [0, 1, 2]);
        assert_eq!(end, Some(Ok(())));
        assert!(job.has_ended());
        assert_eq!(job.progress().done, 2);
        assert!(job.poll(Wait::UntilDone).is_empty());
    }

    #[test]
    fn a_panic_ends_the_job_with_its_reason() {
        let mut job = Job::spawn("exploding", |h: &Handle<u32>| {
            h.send(1);
            panic!("the disk caught fire");
        });
        let (ms, end) = messages(job.poll(Wait::UntilDone));
        assert_eq!(ms, [1]);
        let why = end.unwrap().unwrap_err();
        assert!(
            why.contains("exploding stopped unexpectedly") && why.contains("the disk caught fire"),
            "{why}"
        );
    }

    #[test]
    fn cancel_reaches_the_closure() {
        let (started_tx, started_rx) = channel();
        let mut job = Job::spawn("waiting", move |h: &Handle<&'static str>| {
            let _ = started_tx.send(());
            while !h.cancelled() {
                std::thread::sleep(Duration::from_millis(1));
            }
            h.send("stopped");
        });
        started_rx.recv().unwrap();
        assert!(messages(job.poll(Wait::No)).1.is_none(), "still running");
        job.cancel();
        let (ms, end) = messages(job.poll(Wait::UntilDone));
        assert_eq!(ms, ["stopped"]);
        assert_eq!(end, Some(Ok(())));
    }
}
