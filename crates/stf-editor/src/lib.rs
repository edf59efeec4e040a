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
