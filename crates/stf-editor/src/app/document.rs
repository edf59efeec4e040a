//! The edited document: an edit project (the same JSON that `stf apply` runs), where it
//! lives, and its undo history. Every change goes through [`Document::edit`], so every
//! change can be undone.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use stf_core::project::{Project, SequenceSpec};

use super::error::{EditorError, EditorResult};

/// Consecutive changes with the same label this close in time are one undo step (a
/// slider drag is one edit, not sixty).
const MERGE_WITHIN: Duration = Duration::from_millis(800);
const UNDO_LIMIT: usize = 500;

pub struct Document {
    pub project: Project,
    /// Where the project was read from or last saved to.
    pub path: Option<PathBuf>,
    /// The directory relative paths in the project are relative to.
    pub base: PathBuf,
    /// What is on disk (or what was opened), to tell unsaved work.
    saved: Project,
    undo: Vec<(String, Project)>,
    redo: Vec<(String, Project)>,
    last_edit: Option<(String, Instant)>,
    /// Bumped on every change, undo and redo.
    pub version: u64,
}

impl Document {
    pub fn new(project: Project, path: Option<PathBuf>, base: PathBuf) -> Self {
        Self {
            saved: project.clone(),
            project,
            path,
            base,
            undo: Vec::new(),
            redo: Vec::new(),
            last_edit: None,
            version: 0,
        }
    }

    /// A new project on a target sequence.
    pub fn on_target(target: SequenceSpec, base: PathBuf) -> Self {
        Self::new(Project::on_target(target), None, base)
    }

    /// Applies `change` as one undoable step named `label`. A change that leaves the
    /// project invalid is refused and reported.
    pub fn edit(&mut self, label: &str, change: impl FnOnce(&mut Project)) -> EditorResult<()> {
        let before = self.project.clone();
        change(&mut self.project);
        if self.project == before {
            return Ok(());
        }
        if let Err(source) = self.project.validate() {
            self.project = before;
            return Err(EditorError::Refused {
                label: label.to_string(),
                source: Box::new(source),
            });
        }
        let merge =
            matches!(&self.last_edit, Some((l, at)) if l == label && at.elapsed() < MERGE_WITHIN);
        if !merge {
            self.undo.push((label.to_string(), before));
            if self.undo.len() > UNDO_LIMIT {
                self.undo.remove(0);
            }
        }
        self.last_edit = Some((label.to_string(), Instant::now()));
        self.redo.clear();
        self.version += 1;
        Ok(())
    }

    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    /// The label of the step `undo` would revert.
    pub fn undo_label(&self) -> Option<&str> {
        self.undo.last().map(|(l, _)| l.as_str())
    }

    pub fn redo_label(&self) -> Option<&str> {
        self.redo.last().map(|(l, _)| l.as_str())
    }

    pub fn undo(&mut self) -> bool {
        self.step(true)
    }

    pub fn redo(&mut self) -> bool {
        self.step(false)
    }

    /// Moves the top project of one history onto the other, the current one with it.
    fn step(&mut self, back: bool) -> bool {
        let (from, to) = if back {
            (&mut self.undo, &mut self.redo)
        } else {
            (&mut self.redo, &mut self.undo)
        };
        let Some((label, p)) = from.pop() else {
            return false;
        };
        to.push((label, std::mem::replace(&mut self.project, p)));
        self.last_edit = None;
        self.version += 1;
        true
    }

    /// Whether there is work that is not on disk.
    pub fn is_dirty(&self) -> bool {
        self.project != self.saved
    }

    /// The project with every relative path made absolute, so it can be written anywhere.
    fn absolute(&self) -> Project {
        let mut p = self.project.clone();
        let abs = |path: &mut PathBuf, base: &Path| {
            if path.is_relative() {
                *path = base.join(&*path);
            }
        };
        if let Some(t) = &mut p.target.path {
            abs(t, &self.base);
        }
        for s in p.sources.values_mut() {
            if let Some(t) = &mut s.path {
                abs(t, &self.base);
            }
        }
        for op in &mut p.operations {
            if let stf_core::project::Operation::Paste {
                clip: stf_core::project::ClipRef::File(f),
                ..
            } = op
            {
                abs(f, &self.base);
            }
        }
        p
    }

    /// Writes the project as JSON to `path` (through a temporary file and a rename).
    pub fn save_as(&mut self, path: &Path) -> EditorResult<()> {
        let project = self.absolute();
        let json = project.to_json()?;
        stf_core::io::write::write_atomic(path, json.as_bytes())?;
        self.project = project;
        self.saved = self.project.clone();
        self.path = Some(path.to_path_buf());
        self.base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(())
    }

    /// Reads a project; relative paths in it are relative to its directory.
    pub fn open(path: &Path) -> EditorResult<Self> {
        let project = Project::read(path)?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(Self::new(project, Some(path.to_path_buf()), base))
    }

    /// The recovery copy: the project with absolute paths, for autosave.
    pub fn recovery_json(&self) -> EditorResult<String> {
        Ok(self.absolute().to_json()?)
    }

    /// Work recovered from an autosave: the recovered project over a blank one on the
    /// same target, so it is unsaved (and undoable) until saved again.
    pub fn recovered(path: &Path) -> EditorResult<Self> {
        let read = Self::open(path)?;
        let mut blank = read.project.clone();
        blank.operations.clear();
        blank.paint.clear();
        blank.extract = Default::default();
        let mut d = Self::new(blank, None, read.base.clone());
        let project = read.project;
        d.edit("recover", |p| *p = project)?;
        Ok(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc() -> Document {
        Document::on_target(SequenceSpec::files("/data/frames"), PathBuf::from("/"))
    }

    #[test]
    fn edits_undo_and_redo_in_order() {
        let mut d = doc();
        d.edit("gamma", |p| p.extract.detect.gamma = 5.0).unwrap();
        d.last_edit = None;
        d.edit("beta", |p| p.extract.detect.beta = 3).unwrap();
        assert!(d.is_dirty());
        assert!(d.undo());
        assert_eq!(d.project.extract.detect.beta, 10);
        assert_eq!(d.project.extract.detect.gamma, 5.0);
        assert!(d.undo());
        assert_eq!(d.project.extract.detect.gamma, 12.0);
        assert!(!d.is_dirty());
        assert!(!d.undo());
        assert!(d.redo() && d.redo());
        assert_eq!(
            (
                d.project.extract.detect.gamma,
                d.project.extract.detect.beta
            ),
            (5.0, 3)
        );
        // A new edit clears the redo history.
        d.undo();
        d.edit("lambda", |p| p.extract.detect.lambda = 0.5).unwrap();
        assert!(!d.can_redo());
    }

    #[test]
    fn a_drag_is_one_step_and_invalid_edits_are_refused() {
        let mut d = doc();
        for g in 1..20 {
            d.edit("gamma", |p| p.extract.detect.gamma = g as f32)
                .unwrap();
        }
        assert!(d.undo());
        assert!(!d.can_undo(), "the drag merged into one step");
        assert!(d.edit("lambda", |p| p.extract.detect.lambda = 3.0).is_err());
        assert_eq!(d.project.extract.detect.lambda, 1.0);
    }

    #[test]
    fn save_as_writes_json_that_opens_to_the_same_project() {
        let dir = std::env::temp_dir().join(format!("stf-editor-doc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut d = doc();
        d.edit("gamma", |p| p.extract.detect.gamma = 7.5).unwrap();
        let path = dir.join("p.json");
        d.save_as(&path).unwrap();
        assert!(!d.is_dirty());
        let e = Document::open(&path).unwrap();
        assert_eq!(e.project, d.project);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
