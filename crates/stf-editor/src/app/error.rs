//! Why an editor action did not happen.

use std::path::PathBuf;

/// The error of an editor action: shown in the status line or a dialog, never a panic.
#[derive(Debug, thiserror::Error)]
pub enum EditorError {
    /// From the library: names the file, frame and element.
    #[error(transparent)]
    Core(Box<stf_core::Error>),
    /// The action needs work that is still running in the background.
    #[error("{0}")]
    NotReady(&'static str),
    #[error("select a feature first (click it in the view)")]
    NothingSelected,
    #[error("copy or import a clip first")]
    NoClip,
    #[error("no paste {0}")]
    NoPaste(usize),
    #[error("no source sequence named '{0}'")]
    NoSource(String),
    #[error("this sequence is the source '{0}' already")]
    SourceExists(String),
    #[error("{job}: {reason}")]
    Job { job: String, reason: String },
    #[error("{}: {reason}", path.display())]
    File { path: PathBuf, reason: String },
    /// The project change would leave it invalid; the project is unchanged.
    #[error("{label}: {source}")]
    Refused {
        label: String,
        source: Box<stf_core::Error>,
    },
}

impl From<stf_core::Error> for EditorError {
    fn from(e: stf_core::Error) -> Self {
        Self::Core(Box::new(e))
    }
}

impl EditorError {
    /// Whether the action only waits for background work (worth retrying, not an error).
    pub fn is_waiting(&self) -> bool {
        matches!(self, Self::NotReady(_))
    }
}

pub type EditorResult<T> = Result<T, EditorError>;
