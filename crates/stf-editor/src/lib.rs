//! # stf-editor: the interactive space-time sculpting editor
//!
//! egui (eframe 0.37) over wgpu: a 3D view drawn from a paint callback, a timeline, and
//! panels for detection (§4.1, with painting), features (§6 selection, copy, cut, clips)
//! and paste editing (§5–6: placement, time, fades, trajectory, keyframes). The document
//! is an edit project, the JSON that `stf apply` runs, so whatever the editor saves the
//! command line reproduces.

pub mod app;
pub mod doc;
pub mod scene;
pub mod viewport;

pub use app::{EditorApp, Options};

/// The name of exported frame `t`, as `stf apply` writes it.
pub fn frame_file_name(t: usize, format: stf_core::io::MeshFormat) -> String {
    format!("frame_{t:04}.{}", format.extension())
}
