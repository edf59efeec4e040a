//! # stf-editor: the interactive space-time sculpting editor
//!
//! egui (eframe 0.37) over wgpu: a 3D view drawn from a paint callback, a timeline, and
//! panels for detection (§4.1, with painting), features (§6 selection, copy, cut, clips)
//! and paste editing (§5–6: placement, time, fades, trajectory, keyframes). The document
//! is an edit project, the JSON that `stf apply` runs, and the editor's state is an
//! [`stf_core::session::EditSession`] over it, so whatever the editor exports `stf apply`
//! writes too, by the same code.
//!
//! Layout (as rerun's viewer is laid out): [`app`] holds the state and logic
//! ([`EditorState`], changed only by [`Command`]s, testable without a window) and the
//! window ([`EditorApp`]); [`ui`] has one module per panel; [`scene`] and [`viewport`]
//! make and draw the 3D view.

pub mod app;
pub mod scene;
pub mod ui;
pub mod viewport;

pub use app::{
    Command, Document, EditorApp, EditorError, EditorResult, EditorState, Options, PasteIndex,
};

/// Sets glibc's allocator for frames of hundreds of megabytes made and freed on several
/// threads (ARCHITECTURE.md D19): buffers of 1 MiB and more are mapped and unmapped
/// directly, so a freed frame goes back to the system at once, and two arenas in all, so
/// that freed memory is not stranded in one arena per thread. On 24 frames of 1.35M
/// vertices under `--cache-mb 400` this lowers the peak resident set from 1.76 GB to
/// 1.42 GB (README "Editor streaming"). Call it first thing in `main`; elsewhere it does
/// nothing.
pub fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        const M_MMAP_THRESHOLD: libc::c_int = -3;
        const M_ARENA_MAX: libc::c_int = -8;
        // SAFETY: mallopt only sets allocator parameters; called before other threads
        // start, as glibc asks.
        unsafe {
            libc::mallopt(M_MMAP_THRESHOLD, 1 << 20);
            libc::mallopt(M_ARENA_MAX, 2);
        }
    }
}
