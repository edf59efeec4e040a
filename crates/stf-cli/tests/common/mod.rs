//! Running the `stf` binary from the tests, and checking what it says.
// Each test binary uses a part of this.
#![allow(dead_code, unused_imports, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A `stf` process with the environment every test runs it in.
pub fn stf_command() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_stf"));
    // Mesa's device-select layer prints an "error:" line about XDG_RUNTIME_DIR on
    // headless machines; it is not stf's.
    c.env("NODEVICE_SELECT", "1");
    c
}

pub fn stf(args: &[&str]) -> Output {
    stf_command().args(args).output().expect("run stf")
}

/// `stf demo-sequence <out> <flags>`.
pub fn demo_sequence(out: &Path, flags: &[&str]) -> Output {
    stf(&[&["demo-sequence", s(out)], flags].concat())
}

/// The demo splash of `frames` frames on a grid of `cell`, written at `tmp(tag)`.
pub fn demo_at(tag: &str, frames: &str, cell: &str) -> PathBuf {
    let d = tmp(tag);
    assert_ok(&demo_sequence(&d, &["--frames", frames, "--cell", cell]));
    d
}

/// Removes what a test wrote (files or folders); what is already gone is fine.
pub fn clean(paths: &[&Path]) {
    for p in paths {
        if p.is_dir() {
            let _ = std::fs::remove_dir_all(p);
        } else {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// The arguments of `stf demo-sequence <out> --kind <kind> --resolution <r> <flags>`.
pub fn procedural<'a>(
    out: &'a Path,
    kind: &'a str,
    resolution: &'a str,
    flags: &[&'a str],
) -> Vec<&'a str> {
    let head = [
        "demo-sequence",
        s(out),
        "--kind",
        kind,
        "--resolution",
        resolution,
    ];
    [&head[..], flags].concat()
}

/// What `stf <args>` prints on stdout, as JSON.
pub fn stf_json(args: &[&str]) -> serde_json::Value {
    serde_json::from_slice(&stf(args).stdout).unwrap()
}

/// The real simulation `name` of `shared/data` (or `$STF_DATA`, relative to the workspace),
/// or `None` with a message when it is absent; with `STF_DATA` set it must be there.
pub fn real_scene(name: &str) -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let data = match std::env::var_os("STF_DATA") {
        Some(p) => root.join(p),
        None => root.join("../shared/data"),
    };
    let scene = data.join(name);
    if scene.is_dir() {
        return Some(scene);
    }
    assert!(
        std::env::var_os("STF_DATA").is_none(),
        "STF_DATA has no {name} scene"
    );
    eprintln!("skipping: no real data at {}", scene.display());
    None
}

#[path = "../../../stf-core/tests/support/scratch.rs"]
mod scratch;
/// An empty scratch folder at `tmp(tag)`.
pub use scratch::scratch_dir as tmp_dir;
/// A path for one test, named after the test binary and `tag`; nothing is there yet.
pub use scratch::scratch_path as tmp;

/// `stf CMD INPUT --feature 0 FLAGS...`.
pub fn on_feature_0(cmd: &str, input: &Path, flags: &[&str]) -> Output {
    stf(&[&[cmd, s(input), "--feature", "0"], flags].concat())
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit status 0; else the failure shows stderr.
pub fn assert_ok(o: &Output) {
    assert!(o.status.success(), "{}", stderr(o));
}

/// Exit status 1 and exactly one line `error: ...` on stderr naming every needle, with no
/// control characters, never a panic (101). The backend's one notice (`stf-gpu: ... using
/// the CPU`) may precede it.
pub fn assert_error_line(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with("stf-gpu: "))
        .collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {err:?}");
    assert!(lines[0].starts_with("error: "), "{err}");
    assert!(!lines[0].chars().any(|c| c.is_control()), "{err:?}");
    for n in needles {
        assert!(lines[0].contains(n), "'{n}' not in: {err}");
    }
}
