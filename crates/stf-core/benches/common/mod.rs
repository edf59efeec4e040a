//! Locating the real simulations for the benchmarks.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: failures may panic

use std::path::PathBuf;

/// `STF_DATA`, or `../shared/data` beside the repository; `None` (with a message) when
/// absent, so that benchmarks needing it are skipped.
pub fn data_dir() -> Option<PathBuf> {
    let p = match std::env::var_os("STF_DATA") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
    };
    let p = if p.is_relative() {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(p)
    } else {
        p
    };
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping real-data benchmarks: {} not found", p.display());
        None
    }
}
