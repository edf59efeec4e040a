//! Locating the real simulations of `shared/data`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use std::path::PathBuf;

/// The real-data folder, or `None` (with a message) when it is absent and `STF_DATA` is
/// unset. When `STF_DATA` is set the folder must exist: CI sets it so that a missing folder
/// fails instead of skipping.
pub fn data_dir() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    match std::env::var_os("STF_DATA") {
        Some(p) => {
            let p = PathBuf::from(p);
            let p = if p.is_relative() { root.join(p) } else { p };
            assert!(p.is_dir(), "STF_DATA={} is not a directory", p.display());
            Some(p)
        }
        None => {
            let p = root.join("../shared/data");
            if p.is_dir() {
                Some(p)
            } else {
                eprintln!(
                    "skipping: real data not found at {} and STF_DATA is unset",
                    p.display()
                );
                None
            }
        }
    }
}
