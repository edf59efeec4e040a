//! Edits of an animation (§6): cut, paste and the edits of a pasted clip.

pub mod clip_edit;
pub mod cut;
pub mod footprint;
pub mod paste;

pub use clip_edit::{
    paste_clip_frame, paste_clip_frame_with_stats, paste_preview, placed_on_surface, ClipEdit,
    Interpolation, Key, Keyframes, TrajectoryPoint,
};
pub use cut::{cut_features, cut_frame};
pub use paste::{
    paste_frame, paste_stamps, paste_stamps_with_stats, PasteMode, PasteOptions, PasteStats,
    Placement, StampLayer, Timing,
};
