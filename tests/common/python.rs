//! Running the Python reference tools that scripts/setup installs in target/pyref.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde_json::Value;

/// The reference interpreter: `SOUS_PYREF_PYTHON`, else target/pyref/bin/python.
pub fn reference_python() -> PathBuf {
    if let Ok(p) = std::env::var("SOUS_PYREF_PYTHON") {
        return PathBuf::from(p);
    }
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/pyref/bin/python");
    assert!(
        p.exists(),
        "{} is missing: run scripts/setup to install the reference tools",
        p.display()
    );
    p
}

/// Runs `tests/reference/<script>` with `request` as JSON on stdin and returns its JSON output.
pub fn run_reference(script: &str, request: &Value) -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference")
        .join(script);
    let mut child = Command::new(reference_python())
        .arg(&path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the reference python");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(request.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Shown with the test's output when it fails.
    eprint!("{stderr}");
    let tail: String = {
        let lines: Vec<&str> = stderr.lines().collect();
        lines[lines.len().saturating_sub(30)..].join("\n")
    };
    assert!(
        out.status.success(),
        "{script} failed ({}); its last lines on stderr:\n{tail}",
        out.status
    );
    serde_json::from_slice(&out.stdout).expect("reference JSON")
}
