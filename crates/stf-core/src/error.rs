//! Typed errors. Every error can name the file, the frame and the element it is about, so
//! that a front end prints one line: `<file>: <what> (frame N, face M)`.

use std::fmt;
use std::path::PathBuf;

/// The element of a mesh or file an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Element {
    /// 0-based vertex index in the mesh.
    Vertex(usize),
    /// 0-based triangle index in the mesh.
    Face(usize),
    /// 1-based line of a text file.
    Line(usize),
    /// Byte offset in a binary file.
    Byte(u64),
    /// 0-based index of a space-time feature in a feature set or clip.
    Feature(usize),
    /// 0-based index of a glTF accessor.
    Accessor(usize),
}

impl fmt::Display for Element {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Element::Vertex(i) => write!(f, "vertex {i}"),
            Element::Face(i) => write!(f, "face {i}"),
            Element::Line(i) => write!(f, "line {i}"),
            Element::Byte(i) => write!(f, "byte {i}"),
            Element::Feature(i) => write!(f, "feature {i}"),
            Element::Accessor(i) => write!(f, "accessor {i}"),
        }
    }
}

/// What went wrong, independent of where.
#[derive(Debug, thiserror::Error)]
pub enum ErrorKind {
    /// The operating system refused a read or write.
    #[error("cannot read or write: {0}")]
    Io(#[from] std::io::Error),
    /// A file's contents do not follow its format.
    #[error("malformed {format}: {detail}")]
    Malformed {
        /// The format's name, e.g. `"PLY"`, `"glTF"`.
        format: &'static str,
        /// What is wrong, possibly quoting the input.
        detail: String,
    },
    /// A file ends before its format says it should.
    #[error("truncated {format} file: {detail}")]
    Truncated {
        /// The format's name, e.g. `"PLY"`, `"glTF"`.
        format: &'static str,
        /// What was being read when the data ran out.
        detail: String,
    },
    /// A face names a vertex that does not exist (ARCHITECTURE.md D2).
    #[error("face index {index} out of range (the mesh has {vertices} vertices)")]
    IndexOutOfRange {
        /// The index as read, 0-based; may be negative.
        index: i64,
        /// The number of vertices the mesh has.
        vertices: usize,
    },
    /// A coordinate is NaN or infinite (ARCHITECTURE.md D2).
    #[error("non-finite coordinate (NaN or infinity)")]
    NonFinite,
    /// A mesh, file or clip without the content needed; the text says what is missing.
    #[error("empty mesh: {0}")]
    Empty(&'static str),
    /// A numbered sequence skips a frame number.
    #[error("frame {number} is missing from the numbered sequence (expected {expected})")]
    MissingFrame {
        /// The frame number absent from the file names.
        number: u64,
        /// The file name that was expected for it.
        expected: String,
    },
    /// A sequence specification matched no mesh file.
    #[error("no mesh frames found (looked for .ply, .obj, .gltf, .glb)")]
    NoFrames,
    /// Valid input using a feature stf does not implement.
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// A parameter or argument outside its domain; the text names it.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// An stf container (`.stf`, `.stfx`) or its contents fail validation.
    #[error("corrupt stf file: {0}")]
    Corrupt(String),
    /// An output refused by the output policy (ARCHITECTURE.md D12).
    #[error("refusing to overwrite: {0}")]
    WouldOverwrite(String),
    /// A [`Kernels`](crate::Kernels) backend (e.g. the GPU) failed.
    #[error("kernel failed: {0}")]
    Kernel(String),
    /// The work was stopped through its cancel flag.
    #[error("cancelled")]
    Cancelled,
    /// An input path is not a regular file (ARCHITECTURE.md D13); the text says what it is.
    #[error("not a regular file (it is {0})")]
    NotAFile(&'static str),
    /// An input file exceeds its size limit (ARCHITECTURE.md D13).
    #[error("{what} of {size} bytes is larger than the limit of {limit} bytes")]
    TooLarge {
        /// What was read, e.g. `"the mesh file"`.
        what: &'static str,
        /// Its size in bytes.
        size: u64,
        /// The limit for that kind, in bytes.
        limit: u64,
    },
    /// A coordinate beyond [`COORDINATE_LIMIT`](crate::mesh::COORDINATE_LIMIT)
    /// (ARCHITECTURE.md D2).
    #[error("coordinate {value:e} is beyond ±{limit:e}: areas and volumes would overflow")]
    CoordinateRange {
        /// The coordinate as read.
        value: f32,
        /// The largest magnitude accepted.
        limit: f32,
    },
}

/// An error with its location: file, frame and element, each when known.
#[derive(Debug)]
pub struct Error {
    /// The file the error is about; `None` when not tied to a file.
    pub path: Option<PathBuf>,
    /// The frame: its number in its sequence (`fluid.1004.ply` is frame 1004), or its
    /// 0-based index where only that is known (sequences without numbers count from 0);
    /// `None` when not tied to a frame.
    pub frame: Option<i64>,
    /// The vertex, face, line, byte, feature or accessor; `None` when unknown.
    pub element: Option<Element>,
    /// What went wrong.
    pub kind: ErrorKind,
}

/// The crate's result type, with [`Error`] by default.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An error of this kind with no location yet.
    pub fn new(kind: ErrorKind) -> Self {
        Self {
            path: None,
            frame: None,
            element: None,
            kind,
        }
    }

    /// [`ErrorKind::Malformed`] for the named format.
    pub fn malformed(format: &'static str, detail: impl Into<String>) -> Self {
        Self::new(ErrorKind::Malformed {
            format,
            detail: detail.into(),
        })
    }

    /// [`ErrorKind::Truncated`] for the named format.
    pub fn truncated(format: &'static str, detail: impl Into<String>) -> Self {
        Self::new(ErrorKind::Truncated {
            format,
            detail: detail.into(),
        })
    }

    /// [`ErrorKind::InvalidParameter`].
    pub fn invalid_parameter(detail: impl Into<String>) -> Self {
        Self::new(ErrorKind::InvalidParameter(detail.into()))
    }

    /// [`ErrorKind::Corrupt`].
    pub fn corrupt(detail: impl Into<String>) -> Self {
        Self::new(ErrorKind::Corrupt(detail.into()))
    }

    /// [`ErrorKind::Io`] about `path`.
    pub fn io(path: impl Into<PathBuf>, e: std::io::Error) -> Self {
        Self::new(ErrorKind::Io(e)).with_path(path)
    }

    /// Sets the file, keeping one set closer to the cause.
    pub fn with_path(mut self, path: impl Into<PathBuf>) -> Self {
        if self.path.is_none() {
            self.path = Some(path.into());
        }
        self
    }

    /// Sets the frame (see [`Error::frame`]), keeping one set closer to the cause.
    pub fn with_frame(mut self, frame: i64) -> Self {
        if self.frame.is_none() {
            self.frame = Some(frame);
        }
        self
    }

    /// Sets the element, keeping one set closer to the cause.
    pub fn with_element(mut self, element: Element) -> Self {
        if self.element.is_none() {
            self.element = Some(element);
        }
        self
    }
}

/// The longest message part (a path, a description that may quote input) kept whole.
const MAX_PART: usize = 400;

/// `s` made safe for a one-line message: control characters (terminal escapes, bell,
/// line breaks) written as `\u{..}` escapes, and at most `max_chars` characters kept.
pub fn one_line(s: &str, max_chars: usize) -> String {
    let mut out = String::with_capacity(s.len().min(4 * max_chars));
    for (n, c) in s.chars().enumerate() {
        if n == max_chars {
            out.push('…');
            break;
        }
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(p) = &self.path {
            write!(f, "{}: ", one_line(&p.display().to_string(), MAX_PART))?;
        }
        write!(f, "{}", one_line(&self.kind.to_string(), MAX_PART))?;
        match (self.frame, self.element) {
            (Some(t), Some(e)) => write!(f, " (frame {t}, {e})"),
            (Some(t), None) => write!(f, " (frame {t})"),
            (None, Some(e)) => write!(f, " ({e})"),
            (None, None) => Ok(()),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.kind {
            ErrorKind::Io(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ErrorKind> for Error {
    fn from(kind: ErrorKind) -> Self {
        Self::new(kind)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names_file_frame_and_element() {
        let e = Error::new(ErrorKind::NonFinite)
            .with_path("a/frame_0003.ply")
            .with_frame(3)
            .with_element(Element::Vertex(17));
        assert_eq!(
            e.to_string(),
            "a/frame_0003.ply: non-finite coordinate (NaN or infinity) (frame 3, vertex 17)"
        );
    }

    #[test]
    fn input_bytes_cannot_break_the_line() {
        let e = Error::malformed("PLY", "header: bad: '\u{1b}[2J\u{7}title\r\nnext'")
            .with_path("a\nb.ply");
        let s = e.to_string();
        assert!(!s.chars().any(char::is_control), "{s:?}");
        assert!(s.contains("\\u{1b}[2J"), "{s}");
        let long = Error::malformed("OBJ", "x".repeat(200_000)).to_string();
        assert!(long.chars().count() <= MAX_PART + 1, "{}", long.len());
    }

    #[test]
    fn innermost_location_wins() {
        let e = Error::new(ErrorKind::NonFinite)
            .with_frame(2)
            .with_frame(5)
            .with_path("x")
            .with_path("y");
        assert_eq!(e.frame, Some(2));
        assert_eq!(e.path.as_deref(), Some(std::path::Path::new("x")));
    }
}
