//! The commands that change the editor's state: edits of the project, picks, copies,
//! imports and exports.

use super::*;
use stf_core::project::SequenceSpec;

impl EditorState {
    /// One undoable change of the project named `label`.
    pub fn edit(
        &mut self,
        label: &str,
        change: impl FnOnce(&mut stf_core::project::Project),
    ) -> EditorResult<()> {
        self.doc.edit(label, change)?;
        self.last_change = Instant::now();
        Ok(())
    }

    /// Carries out `command`, and says what happened in the status line (the error too).
    pub fn apply(&mut self, command: Command) -> EditorResult<()> {
        let name = command.name();
        let r = self.run(command);
        if let Err(e) = &r {
            self.status = match e {
                EditorError::NotReady(why) => (*why).to_string(),
                _ => format!("{name}: {e}"),
            };
        }
        r
    }

    fn run(&mut self, command: Command) -> EditorResult<()> {
        match command {
            Command::Undo => {
                if self.doc.undo() {
                    self.status = "undone".into();
                    self.changed();
                }
            }
            Command::Redo => {
                if self.doc.redo() {
                    self.status = "redone".into();
                    self.changed();
                }
            }
            Command::SetDetection(d) => {
                self.edit("detection parameters", |p| p.extract.detect = d)?
            }
            Command::ResetDetection => self.edit("reset detection", |p| {
                p.extract = Default::default();
                p.paint.clear();
            })?,
            Command::Paint(stroke) => self.edit("paint", |p| p.paint.push(stroke))?,
            Command::Pick { feature, add } => {
                if add {
                    match self.selection.iter().position(|&x| x == feature) {
                        Some(k) => {
                            self.selection.remove(k);
                        }
                        None => self.selection.push(feature),
                    }
                } else {
                    self.selection = vec![feature];
                }
                self.status = format!("picked feature {feature}");
                // Show the first picked feature if it is not in this frame.
                let start = self.selection.first().and_then(|id| {
                    let set = self.features()?;
                    let f = &set.features[set.position_of(*id).ok()?];
                    f.at(self.t).is_none().then(|| f.start())
                });
                if let Some(t) = start {
                    self.t = t;
                }
            }
            Command::Select(ids) => self.selection = ids,
            Command::Copy => {
                let ids = self.sorted_selection()?;
                self.status = format!(
                    "copied feature{} {}",
                    if ids.len() > 1 { "s" } else { "" },
                    ids.iter()
                        .map(|i| i.to_string())
                        .collect::<Vec<_>>()
                        .join(",")
                );
                self.current_clip = Some(ClipRef::Features {
                    sequence: None,
                    features: ids,
                    stamp: Default::default(),
                });
            }
            Command::AddSource(spec) => self.add_source(spec)?,
            Command::CopyFromSource { source, features } => {
                if !self.doc.project.sources.contains_key(&source) {
                    return Err(EditorError::NoSource(source));
                }
                let mut ids = features;
                ids.sort_unstable();
                ids.dedup();
                if ids.is_empty() {
                    return Err(EditorError::NothingSelected);
                }
                // Known ids only, once the source's features are at hand (else the copy
                // says so when it runs).
                if let Some(set) = self.source_features(&source) {
                    for &id in &ids {
                        set.position_of(id)?;
                    }
                }
                self.status = format!(
                    "copied {} of '{source}'",
                    ids.iter()
                        .map(|i| format!("#{i}"))
                        .collect::<Vec<_>>()
                        .join(",")
                );
                self.current_clip = Some(ClipRef::Features {
                    sequence: Some(source),
                    features: ids,
                    stamp: Default::default(),
                });
            }
            Command::Cut => {
                let ids = self.sorted_selection()?;
                self.edit("cut", |p| {
                    let at = p
                        .operations
                        .iter()
                        .position(|op| matches!(op, Operation::Paste { .. }))
                        .unwrap_or(p.operations.len());
                    p.operations.insert(at, Operation::Cut { features: ids });
                })?;
                self.run(Command::Copy)?;
            }
            Command::PasteAt(at) => {
                let clip = self.current_clip.clone().ok_or(EditorError::NoClip)?;
                let edit = stf_core::edit::ClipEdit {
                    at,
                    frame: self.project_frame(self.t),
                    ..Default::default()
                };
                self.edit("paste", |p| {
                    p.operations.push(Operation::Paste {
                        clip,
                        edit: Box::new(edit),
                    })
                })?;
                self.selected_paste = self.pastes().len().checked_sub(1).map(PasteIndex);
                self.status = "pasted".into();
            }
            Command::SelectPaste(k) => self.selected_paste = k,
            Command::EditPaste { paste, edit, label } => {
                let op = *self
                    .pastes()
                    .get(paste.0)
                    .ok_or(EditorError::NoPaste(paste.0))?;
                self.edit(label, |p| {
                    if let Some(Operation::Paste { edit: e, .. }) = p.operations.get_mut(op) {
                        *e = edit;
                    }
                })?;
            }
            Command::DeletePaste(paste) => {
                let op = *self
                    .pastes()
                    .get(paste.0)
                    .ok_or(EditorError::NoPaste(paste.0))?;
                self.edit("delete paste", |p| {
                    p.operations.remove(op);
                })?;
                self.changed();
            }
            Command::ImportClip(path) => self.import_clip(&path)?,
            Command::ExportClip(path) => {
                let r = self.current_clip.as_ref().ok_or(EditorError::NoClip)?;
                let clip = self
                    .clip(r)
                    .ok_or(EditorError::NotReady("the clip is still being copied"))?;
                stf_core::io::write_atomic(&path, &clip.to_bytes()?)?;
                self.status = format!("wrote {}", path.display());
            }
            Command::Save(path) => {
                self.doc.save_as(&path)?;
                self.status = format!("saved {}", path.display());
            }
            Command::ExportFrames(dir) => self.export_frames(&dir)?,
            Command::SetFrame(t) => self.t = t.min(self.frame_count().saturating_sub(1)),
            Command::Step { by, wrap } => {
                let n = self.frame_count() as i64;
                if n > 0 {
                    let t = self.t as i64 + by;
                    self.t = if wrap {
                        t.rem_euclid(n)
                    } else {
                        t.clamp(0, n - 1)
                    } as usize;
                }
            }
            Command::CancelExport => {
                if let Some((_, j)) = &self.jobs.export {
                    j.cancel();
                }
            }
            Command::StopExtraction => {
                let session = self
                    .session
                    .as_ref()
                    .ok_or(EditorError::NotReady("no sequence is open"))?;
                self.stopped_features = Some(session.features_key(&SequenceId::Target)?);
                if let Some((_, j)) = &self.jobs.extract {
                    j.cancel();
                }
            }
            Command::StartExtraction => self.stopped_features = None,
        }
        Ok(())
    }

    /// After undo, redo or a deleted paste: the selected paste stays in range.
    fn changed(&mut self) {
        self.last_change = Instant::now();
        let n = self.pastes().len();
        if self.selected_paste.is_some_and(|k| k.0 >= n) {
            self.selected_paste = n.checked_sub(1).map(PasteIndex);
        }
    }

    fn sorted_selection(&self) -> EditorResult<Vec<FeatureId>> {
        if self.selection.is_empty() {
            return Err(EditorError::NothingSelected);
        }
        let mut ids = self.selection.clone();
        ids.sort_unstable();
        ids.dedup();
        Ok(ids)
    }

    /// Adds `spec` to the project's sources under a name of its own (its file or folder
    /// name, made unique). It is opened first, so that a path that is no sequence is
    /// refused before the project changes, and handed to the session as it is.
    fn add_source(&mut self, spec: SequenceSpec) -> EditorResult<()> {
        // The same folder however its path is spelled (a project's relative paths).
        let base = &self.doc.base;
        let resolved = |s: &SequenceSpec| SequenceSpec {
            path: s
                .path
                .as_ref()
                .map(|p| std::fs::canonicalize(base.join(p)).unwrap_or_else(|_| p.clone())),
            ..s.clone()
        };
        let wanted = resolved(&spec);
        let taken = self.doc.project.sources.iter();
        if let Some((name, _)) = taken.clone().find(|(_, s)| resolved(s) == wanted) {
            return Err(EditorError::SourceExists(name.clone()));
        }
        let opened: SharedSource = Arc::from(spec.open(&self.doc.base)?);
        let name = source_name(&spec, &self.doc.project.sources);
        // Opened once: the session keeps it when the edited project reaches it.
        if let Some(session) = &mut self.session {
            session.adopt_source(name.clone(), spec.clone(), opened);
        }
        // Labelled with the name: two additions in a row are two undo steps.
        self.edit(&format!("add source {name}"), |p| {
            p.sources.insert(name.clone(), spec);
        })?;
        self.status = format!("added source '{name}'; extracting its features");
        Ok(())
    }

    fn import_clip(&mut self, path: &Path) -> EditorResult<()> {
        let session = self
            .session
            .as_mut()
            .ok_or(EditorError::NotReady("the frames are loading"))?;
        let clip = FeatureClip::read(path)?;
        let abs = std::fs::canonicalize(path).map_err(|e| stf_core::Error::io(path, e))?;
        let r = ClipRef::File(abs);
        let task = session.clip_task(&r)?;
        self.status = format!("imported {} ({} frames)", path.display(), clip.len());
        session.store_clip(&task, Arc::new(clip), None);
        self.generation += 1;
        self.current_clip = Some(r);
        Ok(())
    }

    /// Writes every edited frame into `dir` in the background: the session's export, the
    /// same code `stf apply` runs.
    fn export_frames(&mut self, dir: &Path) -> EditorResult<()> {
        if self.jobs.export.is_some() {
            return Err(EditorError::NotReady("an export is running"));
        }
        let session = self
            .session
            .as_ref()
            .ok_or(EditorError::NotReady("the frames are loading"))?;
        if self.synced != Some(self.doc.version) {
            return Err(EditorError::NotReady("the project is being updated"));
        }
        let prepared = session.prepared_from_cache().ok_or(EditorError::NotReady(
            "wait for the extraction and the copies to finish",
        ))?;
        let format = self.doc.project.format();
        // USD is one file: the chosen folder gets `edited.usda`.
        let path = if format.is_one_file() {
            dir.join("edited.usda")
        } else {
            dir.to_path_buf()
        };
        let output = FramesOutput {
            up: self.doc.project.output.up,
            fps: self.doc.project.output.fps.unwrap_or(24.0),
            ..FramesOutput::new(path, format)
        };
        let task = session.export_task(prepared, output, &[])?;
        let job = jobs::export(task, self.kernels.clone(), self.repaint.clone())?;
        self.jobs.export = Some((dir.to_path_buf(), job));
        self.status = format!("exporting to {}", dir.display());
        Ok(())
    }
}

/// A name for source `spec` that `taken` does not have: its file's stem or its folder's
/// name, letters, digits, `-` and `_` kept (others become `_`), `_2`, `_3`... appended
/// when it is taken.
fn source_name(
    spec: &SequenceSpec,
    taken: &std::collections::BTreeMap<String, SequenceSpec>,
) -> String {
    let stem = spec
        .path
        .as_deref()
        .and_then(|p| p.file_stem())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "generated".into());
    let stem: String = stem
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let stem = if stem.is_empty() {
        "source".into()
    } else {
        stem
    };
    (1..)
        .map(|k| {
            if k == 1 {
                stem.clone()
            } else {
                format!("{stem}_{k}")
            }
        })
        .find(|n| !taken.contains_key(n))
        .unwrap_or(stem)
}
