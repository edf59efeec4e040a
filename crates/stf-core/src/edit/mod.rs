//! Edits of an animation (§6): cut and paste.

pub mod cut;
pub mod paste;

pub use cut::cut_frame;
pub use paste::{paste_frame, Placement, Timing};
