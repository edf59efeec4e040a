//! Edits of an animation (§6).

pub mod cut;

pub use cut::cut_frame;
