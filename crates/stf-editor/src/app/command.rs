//! Every change the user makes, as a value: the panels and the view emit commands, and
//! [`super::EditorState::apply`] carries them out (so each can be tested without a window).

use std::path::PathBuf;

use glam::Vec3;
use stf_core::detect::{DetectParams, PaintStroke};
use stf_core::edit::ClipEdit;
use stf_core::FeatureId;

/// The index of a paste among the project's paste operations (0 = the first paste), as
/// the paste panel and the timeline list them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct PasteIndex(pub usize);

/// One user action.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    Undo,
    Redo,
    /// New detection parameters (§4.1: β, λ, γ, threshold mode, morphology).
    SetDetection(DetectParams),
    /// Back to the default parameters, without brush strokes.
    ResetDetection,
    /// One brush stroke on the region of its frame.
    Paint(PaintStroke),
    /// Picks a feature: alone, or toggled in the group when `add`.
    Pick {
        feature: FeatureId,
        add: bool,
    },
    /// Replaces the selection.
    Select(Vec<FeatureId>),
    /// Copies the selected features as the current clip.
    Copy,
    /// Adds a sequence to copy features from ([`stf_core::project::Project::sources`]),
    /// named after its file or folder; its features are extracted in the background with
    /// the project's parameters.
    AddSource(stf_core::project::SequenceSpec),
    /// Copies features of a source sequence as the current clip, as [`Command::Copy`]
    /// does the target's.
    CopyFromSource {
        source: String,
        features: Vec<FeatureId>,
    },
    /// Cuts the selected features (a cut before every paste) and copies them.
    Cut,
    /// Pastes the current clip with its base at this point on the surface (`None`: where
    /// it was copied) and its first frame at the current frame.
    PasteAt(Option<Vec3>),
    SelectPaste(Option<PasteIndex>),
    /// Replaces a paste's edit; `label` names the undo step (a drag is one step).
    EditPaste {
        paste: PasteIndex,
        edit: Box<ClipEdit>,
        label: &'static str,
    },
    DeletePaste(PasteIndex),
    /// Reads a clip file as the current clip.
    ImportClip(PathBuf),
    /// Writes the current clip to a file.
    ExportClip(PathBuf),
    /// Saves the project as JSON.
    Save(PathBuf),
    /// Writes every edited frame into a new folder in the background, as `stf apply`.
    ExportFrames(PathBuf),
    /// Shows frame t.
    SetFrame(usize),
    /// Moves by `by` frames, wrapping around the ends when `wrap`.
    Step {
        by: i64,
        wrap: bool,
    },
    /// Stops the running export.
    CancelExport,
    /// Stops the whole sequence's extraction for the current parameters (at its next
    /// frame) and does not start it again until [`Command::StartExtraction`] or a change
    /// of the parameters.
    StopExtraction,
    /// Lets a stopped extraction run again.
    StartExtraction,
}

impl Command {
    /// The word the status line uses for it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Undo => "undo",
            Self::Redo => "redo",
            Self::SetDetection(_) => "detection parameters",
            Self::ResetDetection => "reset detection",
            Self::Paint(_) => "paint",
            Self::Pick { .. } => "pick",
            Self::Select(_) => "select",
            Self::Copy => "copy",
            Self::AddSource(_) => "add source",
            Self::CopyFromSource { .. } => "copy from source",
            Self::Cut => "cut",
            Self::PasteAt(_) => "paste",
            Self::SelectPaste(_) => "select paste",
            Self::EditPaste { label, .. } => label,
            Self::DeletePaste(_) => "delete paste",
            Self::ImportClip(_) => "import clip",
            Self::ExportClip(_) => "export clip",
            Self::Save(_) => "save",
            Self::ExportFrames(_) => "export",
            Self::SetFrame(_) | Self::Step { .. } => "frame",
            Self::CancelExport => "cancel export",
            Self::StopExtraction => "stop extraction",
            Self::StartExtraction => "start extraction",
        }
    }
}
