//! Scratch paths for tests, shared by the crates' test binaries (included by `#[path]`).
// Each includer uses a part of this.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::PathBuf;

/// A path under the temporary directory named after the package, the test binary, `tag`
/// and the process, so that test binaries running at once never meet; nothing is there yet.
pub fn scratch_path(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "{}-{}-{tag}-{}",
        env!("CARGO_PKG_NAME"),
        env!("CARGO_CRATE_NAME"),
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// An empty folder at [`scratch_path`].
pub fn scratch_dir(tag: &str) -> PathBuf {
    let d = scratch_path(tag);
    std::fs::create_dir_all(&d).unwrap();
    d
}
