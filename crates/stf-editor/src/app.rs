//! The editor window: menus, the detection, features and paste panels, the timeline and
//! the 3D view, over one [`Document`].

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use eframe::egui::{self, Color32, Key, Modifiers, Pos2, Rect, Sense, Stroke};
use eframe::egui_wgpu;
use glam::Vec3;
use stf_core::clip::FeatureClip;
use stf_core::detect::{FrameGeometry, MorphOp, PaintMode, PaintStroke, ThresholdMode};
use stf_core::edit::clip_edit::{Interpolation, Key as EditKey, TrajectoryPoint};
use stf_core::edit::{ClipEdit, Placement};
use stf_core::extract::{ExtractParams, FeatureSet};
use stf_core::kernels::Kernels;
use stf_core::mesh::Aabb;
use stf_core::project::{ClipRef, Operation, PreparedProject, Procedural, SequenceSpec};
use stf_core::TriMesh;

use crate::doc::Document;
use crate::scene::{
    self, clip_key, clips_for, extraction_key, needs_features, ColorMode, CurrentFrame, Job,
    JobResult, SharedFrames,
};
use crate::viewport::{Camera, SceneData, ViewportCallback, ViewportResources};

/// How the editor was started.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// A sequence (directory, pattern, file) or a project (`.json`); `None`: the demo.
    pub input: Option<PathBuf>,
    pub backend: stf_gpu::Backend,
    /// The autosave file; `None`: no autosave.
    pub recovery: Option<PathBuf>,
    /// The frame shown first.
    pub frame: Option<usize>,
}

/// The built-in demo animation (the `stf demo` splash, 48 frames).
pub fn demo_target() -> SequenceSpec {
    SequenceSpec {
        path: None,
        generate: Some(Procedural::Drop {
            frames: 48,
            cell: stf_core::synth::DemoDrop::default().cell,
        }),
        frames: None,
        weld: None,
        repeat: None,
        paint: Vec::new(),
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tool {
    /// Click picks a feature (with Ctrl or Shift: adds it to the group); drag orbits.
    Select,
    /// Drag paints the region.
    Paint,
    /// Click places the current clip on the surface.
    Place,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Axis {
    X,
    Y,
    Z,
    /// The ring: rotation about the vertical.
    TurnZ,
    /// The square: uniform scale.
    Scale,
}

enum Modal {
    /// Unsaved work would be dropped by `then`.
    Discard(Then),
    Recover(PathBuf),
    Error(String),
}

#[derive(Clone)]
enum Then {
    Close,
    Open(PathBuf),
    Demo,
    Target(SequenceSpec),
}

#[derive(Default)]
struct Jobs {
    load: Option<Job>,
    extract: Option<Job>,
    copies: Vec<Job>,
    export: Option<Job>,
}

struct LibraryEntry {
    path: PathBuf,
    frames: usize,
    thumbnail: Option<egui::TextureHandle>,
}

/// Text fields for paths (the dialogs of the editor: they work headless too).
#[derive(Default)]
pub struct Paths {
    /// A static plane target: resolution, size (m), height (m), frames.
    pub plane: (usize, f32, f32, usize),
    pub open: String,
    pub save: String,
    pub export: String,
    pub clip: String,
    pub library: String,
}

pub struct EditorApp {
    pub doc: Document,
    frames: Option<SharedFrames>,
    name: String,
    bbox: Aabb,
    pub features: Option<Arc<FeatureSet>>,
    features_key: String,
    /// The extraction key whose extraction failed (not retried until it changes).
    failed_extraction: Option<String>,
    /// The key of the extraction running in the background.
    extracting: String,
    /// Threads for the work a change waits for (the current frame), apart from rayon's
    /// global pool where background extraction runs, so it never queues behind it.
    interactive: Option<rayon::ThreadPool>,
    current: Option<CurrentFrame>,
    clips: HashMap<String, Arc<FeatureClip>>,
    /// Clips whose copy failed (not retried until the parameters change).
    failed_clips: std::collections::HashSet<String>,
    pub current_clip: Option<ClipRef>,
    prepared: Option<PreparedProject>,
    prepared_key: String,
    edited: Option<(usize, u64, Arc<TriMesh>, Vec<Vec3>)>,
    jobs: Jobs,
    last_change: Instant,
    kernels: Arc<dyn Kernels>,
    pub t: usize,
    pub playing: bool,
    pub looping: bool,
    pub fps: f32,
    play_clock: f64,
    pub camera: Camera,
    framed: bool,
    pub color_mode: ColorMode,
    pub show_edits: bool,
    pub tool: Tool,
    pub brush_radius: f32,
    pub brush_mode: PaintMode,
    pub selection: Vec<stf_core::FeatureId>,
    pub selected_op: Option<usize>,
    scene: Arc<SceneData>,
    scene_key: String,
    scene_version: u64,
    pub paths: Paths,
    library: Vec<LibraryEntry>,
    pub status: String,
    modal: Option<Modal>,
    allow_close: bool,
    recovery: Option<PathBuf>,
    last_autosave: Instant,
    autosaved_version: u64,
    gizmo_drag: Option<Axis>,
    trajectory_drag: Option<u32>,
    /// The selected paste's placement on the surface and footprint at a frame, for the
    /// gizmo and the footprint overlay: (paste, frame, edit) it was made for.
    preview: Option<(usize, usize, ClipEdit, Option<PastePreview>)>,
    morph_kind: usize,
    morph_order: usize,
    /// Milliseconds from the last parameter change to its detected current frame.
    pub last_detect_ms: f64,
    pub frame_times: Vec<f64>,
    start_frame: Option<usize>,
    /// Where the 3D view was last laid out (for tests and picking).
    pub viewport_rect: Rect,
    /// How often unsaved work is written to the recovery file.
    pub autosave_every: std::time::Duration,
}

fn kernels_for(backend: stf_gpu::Backend) -> Arc<dyn Kernels> {
    match stf_gpu::kernels(backend) {
        Ok(k) => Arc::from(k),
        Err(e) => {
            log::warn!("{e}; using the CPU");
            Arc::new(stf_core::CpuKernels)
        }
    }
}

impl EditorApp {
    pub fn new(cc: &eframe::CreationContext<'_>, options: Options) -> Self {
        if let Some(rs) = cc.wgpu_render_state.as_ref() {
            let res = ViewportResources::new(&rs.device, rs.target_format);
            rs.renderer.write().callback_resources.insert(res);
        }
        let (doc, status) = match &options.input {
            None => (
                Document::on_target(demo_target(), PathBuf::from(".")),
                String::new(),
            ),
            Some(p) if p.extension().is_some_and(|e| e == "json") => match Document::open(p) {
                Ok(d) => (d, format!("opened {}", p.display())),
                Err(e) => (
                    Document::on_target(demo_target(), PathBuf::from(".")),
                    format!("cannot open {}: {e}; showing the demo", p.display()),
                ),
            },
            Some(p) => {
                let abs = std::fs::canonicalize(p).unwrap_or_else(|_| p.clone());
                (
                    Document::on_target(SequenceSpec::files(abs), PathBuf::from(".")),
                    String::new(),
                )
            }
        };
        let mut app = Self {
            doc,
            frames: None,
            name: String::new(),
            bbox: Aabb::EMPTY,
            features: None,
            features_key: String::new(),
            failed_extraction: None,
            extracting: String::new(),
            interactive: rayon::ThreadPoolBuilder::new()
                .thread_name(|i| format!("stf-editor interactive {i}"))
                .build()
                .ok(),
            current: None,
            clips: HashMap::new(),
            failed_clips: Default::default(),
            current_clip: None,
            prepared: None,
            prepared_key: String::new(),
            edited: None,
            jobs: Jobs::default(),
            last_change: Instant::now(),
            kernels: kernels_for(options.backend),
            t: 0,
            playing: false,
            looping: true,
            fps: 24.0,
            play_clock: 0.0,
            camera: Camera::default(),
            framed: false,
            color_mode: ColorMode::Curvature,
            show_edits: true,
            tool: Tool::Select,
            brush_radius: 0.03,
            brush_mode: PaintMode::Add,
            selection: Vec::new(),
            selected_op: None,
            scene: Arc::new(SceneData::default()),
            scene_key: String::new(),
            scene_version: 0,
            paths: Paths {
                plane: (176, 2.0, 0.15, 80),
                save: "project.json".into(),
                export: "edited".into(),
                clip: "clip.stf".into(),
                library: "clips".into(),
                ..Default::default()
            },
            library: Vec::new(),
            status,
            modal: None,
            allow_close: false,
            recovery: options.recovery.clone(),
            last_autosave: Instant::now(),
            autosaved_version: 0,
            gizmo_drag: None,
            trajectory_drag: None,
            preview: None,
            morph_kind: 3,
            morph_order: 2,
            last_detect_ms: 0.0,
            frame_times: Vec::new(),
            start_frame: options.frame,
            viewport_rect: Rect::NOTHING,
            autosave_every: std::time::Duration::from_secs(10),
        };
        if let Some(r) = &app.recovery {
            if r.is_file() {
                app.modal = Some(Modal::Recover(r.clone()));
            }
        }
        app.start_loading(&cc.egui_ctx);
        app
    }

    fn repaint_fn(ctx: &egui::Context) -> impl Fn() + Send + Sync + 'static {
        let ctx = ctx.clone();
        move || ctx.request_repaint()
    }

    fn start_loading(&mut self, ctx: &egui::Context) {
        self.frames = None;
        self.features = None;
        self.features_key.clear();
        self.failed_extraction = None;
        self.current = None;
        self.clips.clear();
        self.failed_clips.clear();
        self.prepared = None;
        self.prepared_key.clear();
        self.edited = None;
        self.framed = false;
        self.selection.clear();
        self.selected_op = None;
        self.jobs = Jobs::default();
        self.jobs.load = Some(Job::load(
            self.doc.project.target.clone(),
            self.doc.base.clone(),
            Self::repaint_fn(ctx),
        ));
    }

    /// Whether loading, extraction and copies are done (the screenshot mode waits for it).
    pub fn is_idle(&self) -> bool {
        self.jobs.load.is_none()
            && self.jobs.extract.is_none()
            && self.jobs.copies.is_empty()
            && self.jobs.export.is_none()
            && self.frames.is_some()
            && {
                let key = extraction_key(&self.doc.project);
                self.features_key == key || self.failed_extraction.as_ref() == Some(&key)
            }
    }

    /// |R| of the current frame under the current parameters.
    pub fn region_len(&self) -> Option<usize> {
        self.current.as_ref().map(|c| c.detection.region.len())
    }

    /// Whether a dialog is open, and its heading.
    pub fn modal_title(&self) -> Option<&'static str> {
        self.modal.as_ref().map(|m| match m {
            Modal::Discard(_) => "Unsaved changes",
            Modal::Recover(_) => "Recover unsaved work?",
            Modal::Error(_) => "Error",
        })
    }

    pub fn frame_count(&self) -> usize {
        self.frames.as_ref().map_or(0, |f| f.0.len())
    }

    fn source_mesh(&self) -> Option<&TriMesh> {
        self.frames.as_ref().and_then(|f| f.0.get(self.t))
    }

    fn poll_jobs(&mut self, ctx: &egui::Context) {
        if let Some(job) = &self.jobs.load {
            if let Ok(r) = job.result.try_recv() {
                self.jobs.load = None;
                match r {
                    JobResult::Loaded(Ok((frames, name))) => {
                        self.bbox = frames
                            .iter()
                            .fold(Aabb::EMPTY, |b, m| b.union(m.bounding_box()));
                        self.brush_radius = 0.02 * self.bbox.diagonal().max(1e-3);
                        self.name = name;
                        self.t = self
                            .start_frame
                            .take()
                            .unwrap_or(0)
                            .min(frames.len().saturating_sub(1));
                        self.frames = Some(SharedFrames(Arc::new(frames)));
                        self.status =
                            format!("loaded {} ({} frames)", self.name, self.frame_count());
                    }
                    JobResult::Loaded(Err(e)) => self.modal = Some(Modal::Error(e)),
                    _ => {}
                }
            }
        }
        if let Some(job) = &self.jobs.extract {
            if let Ok(r) = job.result.try_recv() {
                self.jobs.extract = None;
                if let JobResult::Extracted { key, result } = r {
                    match result {
                        Ok(set) => {
                            self.features = Some(Arc::new(set));
                            self.features_key = key;
                            self.prepared_key.clear();
                        }
                        Err(e) if e == scene::CANCELLED => {}
                        Err(e) => {
                            self.status = format!("extraction failed: {e}");
                            self.failed_extraction = Some(key);
                        }
                    }
                }
            }
        }
        let mut copies = std::mem::take(&mut self.jobs.copies);
        copies.retain(|job| match job.result.try_recv() {
            Ok(JobResult::Copied { key, result }) => {
                match result {
                    Ok(c) => {
                        self.clips.insert(key, Arc::new(c));
                        self.prepared_key.clear();
                    }
                    Err(e) => {
                        self.status = format!("copy failed: {e}");
                        self.failed_clips.insert(key);
                    }
                }
                false
            }
            Ok(_) => false,
            Err(std::sync::mpsc::TryRecvError::Empty) => true,
            Err(_) => false,
        });
        self.jobs.copies = copies;
        if let Some(job) = &self.jobs.export {
            if let Ok(r) = job.result.try_recv() {
                self.jobs.export = None;
                self.status = match r {
                    JobResult::Exported(Ok(n)) => {
                        format!("exported {n} frames to {}", self.paths.export)
                    }
                    JobResult::Exported(Err(e)) => format!("export: {e}"),
                    _ => String::new(),
                };
            }
        }
        // Extraction follows the parameters once they have been still for a moment.
        let key = extraction_key(&self.doc.project);
        if let Some(job) = &self.jobs.extract {
            if self.extracting != key {
                // The parameters moved on: stop the stale extraction.
                job.cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        }
        let dragging = ctx.input(|i| i.pointer.any_down());
        if let Some(frames) = &self.frames {
            if key != self.features_key
                && self.failed_extraction.as_ref() != Some(&key)
                && self.jobs.extract.is_none()
                && !dragging
                && self.last_change.elapsed().as_millis() > 250
            {
                self.extracting = key.clone();
                self.jobs.extract = Some(Job::extract(
                    self.kernels.clone(),
                    frames.clone(),
                    self.name.clone(),
                    &self.doc.project,
                    Self::repaint_fn(ctx),
                ));
            } else if key != self.features_key {
                ctx.request_repaint_after(std::time::Duration::from_millis(100));
            }
        }
        // Clips the operations (or the current clip) need and nobody is copying.
        if let (Some(frames), Some(features)) = (&self.frames, &self.features) {
            if self.features_key == key && self.jobs.copies.is_empty() {
                let wanted = self
                    .doc
                    .project
                    .operations
                    .iter()
                    .filter_map(|op| match op {
                        Operation::Paste { clip, .. } => Some(clip.clone()),
                        Operation::Cut { .. } => None,
                    })
                    .chain(self.current_clip.clone());
                for clip in wanted {
                    let k = clip_key(&clip, &key);
                    if !self.clips.contains_key(&k) && !self.failed_clips.contains(&k) {
                        self.jobs.copies.push(Job::copy(
                            self.kernels.clone(),
                            frames.clone(),
                            features.clone(),
                            &self.doc.project,
                            clip,
                            k,
                            self.doc.base.clone(),
                            Self::repaint_fn(ctx),
                        ));
                        break;
                    }
                }
            }
        }
    }

    /// The current frame's detection under the current parameters, recomputed when
    /// either changed.
    fn update_current(&mut self) {
        let Some(frames) = &self.frames else { return };
        let Some(mesh) = frames.0.get(self.t) else {
            return;
        };
        let key = format!("{}|{}", self.t, extraction_key(&self.doc.project));
        if self.current.as_ref().is_some_and(|c| c.key == key) {
            return;
        }
        let start = Instant::now();
        let t = self.t;
        let previous = self.current.take();
        let (kernels, project) = (self.kernels.as_ref(), &self.doc.project);
        let work = || {
            let geometry = match previous {
                Some(c) if c.t == t => c.geometry,
                _ => FrameGeometry::build(mesh),
            };
            let d = stf_core::detect::detect(
                mesh,
                &geometry,
                t,
                &project.extract.detect,
                &stf_core::Run::on(kernels).painted(&project.paint),
            )
            .map_err(|e| e.to_string());
            (geometry, d)
        };
        let (geometry, result) = match &self.interactive {
            Some(pool) => pool.install(work),
            None => work(),
        };
        match result {
            Ok(detection) => {
                self.current = Some(CurrentFrame {
                    t: self.t,
                    key,
                    geometry,
                    detection,
                });
                self.last_detect_ms = start.elapsed().as_secs_f64() * 1e3;
            }
            Err(e) => self.status = format!("detection: {e}"),
        }
    }

    /// The prepared project for the live preview, when every clip it needs is ready.
    fn update_prepared(&mut self) {
        if self.frames.is_none() {
            return;
        }
        let ext = extraction_key(&self.doc.project);
        let needs = needs_features(&self.doc.project);
        if needs && self.features_key != ext {
            self.prepared = None;
            return;
        }
        let structure = format!(
            "{}|{}|{}",
            ext,
            serde_json::to_string(
                &self
                    .doc
                    .project
                    .operations
                    .iter()
                    .map(|op| match op {
                        Operation::Cut { features } => format!("cut{features:?}"),
                        Operation::Paste { clip, .. } =>
                            serde_json::to_string(clip).unwrap_or_default(),
                    })
                    .collect::<Vec<_>>()
            )
            .unwrap_or_default(),
            self.clips.len()
        );
        if structure == self.prepared_key {
            // Only edits changed: update them in place (no clip is copied again).
            if let Some(p) = &mut self.prepared {
                let edits = self
                    .doc
                    .project
                    .operations
                    .iter()
                    .filter_map(|op| match op {
                        Operation::Paste { edit, .. } => Some((**edit).clone()),
                        Operation::Cut { .. } => None,
                    });
                for ((_, e), new) in p.pastes.iter_mut().zip(edits) {
                    *e = new;
                }
                p.project = self.doc.project.clone();
            }
            return;
        }
        self.prepared = None;
        if self.doc.project.operations.is_empty() {
            self.prepared_key = structure;
            return;
        }
        match self.assemble() {
            Ok(p) => {
                self.prepared = Some(p);
                self.prepared_key = structure;
            }
            Err(Unready::Waiting(_)) => {}
            Err(Unready::Failed(e)) => self.status = format!("preview: {e}"),
        }
    }

    /// The edited frame at `t` (cached per document version).
    fn edited_mesh(&mut self) -> Option<(Arc<TriMesh>, Vec<Vec3>)> {
        let p = self.prepared.as_ref()?;
        if let Some((t, v, m, n)) = &self.edited {
            if *t == self.t && *v == self.doc.version {
                return Some((m.clone(), n.clone()));
            }
        }
        use stf_core::extract::FrameSource;
        match p.load(self.t) {
            Ok((m, _)) => {
                let vt = stf_core::mesh::VertexTriangles::build(&m);
                let n = stf_core::mesh::measures::vertex_normals(&m, &vt);
                let m = Arc::new(m);
                self.edited = Some((self.t, self.doc.version, m.clone(), n.clone()));
                Some((m, n))
            }
            Err(e) => {
                self.status = format!("preview frame {}: {e}", self.t);
                None
            }
        }
    }

    fn showing_edits(&self) -> bool {
        self.show_edits && !self.doc.project.operations.is_empty() && self.prepared.is_some()
    }

    fn update_scene(&mut self) {
        let Some(mesh) = self.source_mesh() else {
            return;
        };
        let showing = self.showing_edits();
        let key = format!(
            "{}|{}|{:?}|{:?}|{}|{}|{}",
            self.t,
            self.doc.version,
            self.color_mode,
            self.selection,
            self.features_key,
            self.current.as_ref().map_or("", |c| c.key.as_str()),
            showing
        );
        if key == self.scene_key {
            return;
        }
        let mesh = mesh.clone();
        self.scene_version += 1;
        let data = if showing {
            match self.edited_mesh() {
                Some((m, n)) => {
                    let c = vec![[0.55, 0.68, 0.85]; m.vertex_count()];
                    scene::scene_data(self.scene_version, &m, &n, &c, self.bbox)
                }
                None => return,
            }
        } else {
            let det = self
                .current
                .as_ref()
                .filter(|c| c.t == self.t)
                .map(|c| &c.detection);
            let colors = scene::source_colors(
                &mesh,
                self.t,
                self.color_mode,
                det,
                self.doc.project.extract.detect.gamma,
                self.features.as_deref(),
                &self.selection,
            );
            let normals = match self.current.as_ref().filter(|c| c.t == self.t) {
                Some(c) => c.geometry.normals.clone(),
                None => FrameGeometry::build(&mesh).normals,
            };
            scene::scene_data(self.scene_version, &mesh, &normals, &colors, self.bbox)
        };
        self.scene = Arc::new(data);
        self.scene_key = key;
    }

    /// One undoable change of the project, through which the UI makes every edit.
    pub fn edit(&mut self, label: &str, change: impl FnOnce(&mut stf_core::project::Project)) {
        match self.doc.edit(label, change) {
            Ok(()) => self.last_change = Instant::now(),
            Err(e) => self.status = format!("{label}: {e}"),
        }
    }

    // --- actions ----------------------------------------------------------------------

    pub fn undo(&mut self) {
        if self.doc.undo() {
            self.status = "undone".into();
            self.last_change = Instant::now();
            self.clamp_selection();
        }
    }

    pub fn redo(&mut self) {
        if self.doc.redo() {
            self.status = "redone".into();
            self.last_change = Instant::now();
            self.clamp_selection();
        }
    }

    fn clamp_selection(&mut self) {
        let pastes = self.paste_indices().len();
        if self.selected_op.is_some_and(|k| k >= pastes) {
            self.selected_op = pastes.checked_sub(1);
        }
    }

    /// Operation indices of the paste operations.
    fn paste_indices(&self) -> Vec<usize> {
        self.doc
            .project
            .operations
            .iter()
            .enumerate()
            .filter(|(_, op)| matches!(op, Operation::Paste { .. }))
            .map(|(i, _)| i)
            .collect()
    }

    /// Copies the selected features as the current clip.
    pub fn copy_selection(&mut self) {
        if self.selection.is_empty() {
            self.status = "select a feature first (click it in the view)".into();
            return;
        }
        let mut ids = self.selection.clone();
        ids.sort_unstable();
        self.current_clip = Some(ClipRef::Features {
            sequence: None,
            features: ids.clone(),
            stamp: Default::default(),
        });
        self.status = format!(
            "copied feature{} {ids:?}",
            if ids.len() > 1 { "s" } else { "" }
        );
    }

    /// Cuts the selected features (a cut operation before every paste).
    pub fn cut_selection(&mut self) {
        if self.selection.is_empty() {
            self.status = "select a feature first".into();
            return;
        }
        let mut ids = self.selection.clone();
        ids.sort_unstable();
        self.edit("cut", |p| {
            let at = p
                .operations
                .iter()
                .position(|op| matches!(op, Operation::Paste { .. }))
                .unwrap_or(p.operations.len());
            p.operations.insert(at, Operation::Cut { features: ids });
        });
        self.copy_selection();
    }

    /// Pastes the current clip with its anchor at `at` and its first frame at the current
    /// frame.
    pub fn paste_at(&mut self, at: Option<Vec3>) {
        let Some(clip) = self.current_clip.clone() else {
            self.status = "copy or import a clip first".into();
            return;
        };
        let edit = ClipEdit {
            at,
            frame: self.t as i64,
            ..Default::default()
        };
        self.edit("paste", |p| {
            p.operations.push(Operation::Paste {
                clip,
                edit: Box::new(edit),
            })
        });
        self.selected_op = Some(self.paste_indices().len().saturating_sub(1));
        self.status = "pasted".into();
    }

    pub fn import_clip(&mut self, path: &Path) {
        match FeatureClip::read(path).map_err(|e| e.to_string()) {
            Ok(c) => {
                let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
                let r = ClipRef::File(abs);
                let k = clip_key(&r, &extraction_key(&self.doc.project));
                self.status = format!("imported {} ({} frames)", path.display(), c.len());
                self.clips.insert(k, Arc::new(c));
                self.current_clip = Some(r);
            }
            Err(e) => self.status = format!("import {}: {e}", path.display()),
        }
    }

    pub fn export_clip(&mut self, path: &Path) {
        let Some(clip) = &self.current_clip else {
            self.status = "copy a clip first".into();
            return;
        };
        let k = clip_key(clip, &extraction_key(&self.doc.project));
        let Some(c) = self.clips.get(&k) else {
            self.status = "the clip is still being copied".into();
            return;
        };
        match c
            .to_bytes()
            .map_err(|e| e.to_string())
            .and_then(|b| stf_core::io::write_atomic(path, &b).map_err(|e| e.to_string()))
        {
            Ok(()) => self.status = format!("wrote {}", path.display()),
            Err(e) => self.status = format!("export clip: {e}"),
        }
    }

    pub fn save(&mut self, path: &Path) {
        match self.doc.save_as(path) {
            Ok(()) => {
                self.status = format!("saved {}", path.display());
                if let Some(r) = &self.recovery {
                    let _ = std::fs::remove_file(r);
                }
            }
            Err(e) => self.modal = Some(Modal::Error(format!("save: {e}"))),
        }
    }

    /// The project assembled from the frames, features and clips at hand, the way
    /// `stf apply` would prepare it.
    fn assemble(&self) -> Result<PreparedProject, Unready> {
        let Some(frames) = &self.frames else {
            return Err(Unready::Waiting("the frames are loading"));
        };
        let ext = extraction_key(&self.doc.project);
        let needs = needs_features(&self.doc.project);
        if needs && self.features_key != ext {
            return Err(Unready::Waiting("wait for the extraction to finish"));
        }
        let clips = clips_for(&self.doc.project, &ext, &self.clips)
            .ok_or(Unready::Waiting("wait for the clips to be copied"))?;
        let features = if needs { self.features.clone() } else { None };
        PreparedProject::from_parts(
            self.doc.project.clone(),
            Arc::new(frames.clone()),
            features,
            clips.into_iter().map(Arc::new).collect(),
        )
        .map_err(|e| Unready::Failed(e.to_string()))
    }

    /// Exports every edited frame to `dir` in the background.
    pub fn export_frames(&mut self, ctx: &egui::Context, dir: &Path) {
        match self.assemble() {
            Ok(p) => {
                self.jobs.export = Some(Job::export(p, dir.to_path_buf(), Self::repaint_fn(ctx)))
            }
            Err(Unready::Waiting(why)) => self.status = why.into(),
            Err(Unready::Failed(e)) => self.status = format!("export: {e}"),
        }
    }

    fn open_input(&mut self, ctx: &egui::Context, path: &Path) {
        let doc = if path.extension().is_some_and(|e| e == "json") {
            Document::open(path)
        } else {
            let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
            Ok(Document::on_target(
                SequenceSpec::files(abs),
                PathBuf::from("."),
            ))
        };
        match doc {
            Ok(d) => {
                self.doc = d;
                self.current_clip = None;
                self.start_loading(ctx);
            }
            Err(e) => self.modal = Some(Modal::Error(e)),
        }
    }

    /// Starts a new project on `target` (asking first if that drops unsaved work); a clip
    /// file stays current.
    pub fn new_target(&mut self, ctx: &egui::Context, target: SequenceSpec) {
        self.guarded(ctx, Then::Target(target));
    }

    /// Runs `then` now, or after asking when it would drop unsaved work.
    fn guarded(&mut self, ctx: &egui::Context, then: Then) {
        if self.doc.is_dirty() {
            self.modal = Some(Modal::Discard(then));
        } else {
            self.run_then(ctx, then);
        }
    }

    fn run_then(&mut self, ctx: &egui::Context, then: Then) {
        match then {
            Then::Close => {
                self.allow_close = true;
                if let Some(r) = &self.recovery {
                    let _ = std::fs::remove_file(r);
                }
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
            Then::Open(p) => self.open_input(ctx, &p),
            Then::Demo => {
                self.doc = Document::on_target(demo_target(), PathBuf::from("."));
                self.current_clip = None;
                self.start_loading(ctx);
            }
            Then::Target(spec) => {
                // A clip file stays current (copy from one sequence, paste into another);
                // features of the old target mean nothing on the new one.
                if !matches!(self.current_clip, Some(ClipRef::File(_))) {
                    self.current_clip = None;
                }
                self.doc = Document::on_target(spec, PathBuf::from("."));
                self.start_loading(ctx);
            }
        }
    }

    fn autosave(&mut self) {
        let Some(path) = &self.recovery else { return };
        if !self.doc.is_dirty()
            || self.doc.version == self.autosaved_version
            || self.last_autosave.elapsed() < self.autosave_every
        {
            return;
        }
        self.last_autosave = Instant::now();
        self.autosaved_version = self.doc.version;
        if let Ok(json) = self.doc.recovery_json() {
            if let Some(d) = path.parent() {
                let _ = std::fs::create_dir_all(d);
            }
            if let Err(e) = stf_core::io::write_atomic(path, json.as_bytes()) {
                self.status = format!("autosave: {e}");
            }
        }
    }

    fn refresh_library(&mut self, ctx: &egui::Context) {
        self.library.clear();
        let dir = PathBuf::from(&self.paths.library);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            self.status = format!("{}: not a folder", dir.display());
            return;
        };
        let mut paths: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "stf"))
            .collect();
        paths.sort();
        for path in paths.into_iter().take(64) {
            let clip = FeatureClip::read(&path).ok();
            let (frames, thumbnail) = match clip {
                Some(c) => (c.len(), thumbnail(ctx, &path, &c)),
                None => (0, None),
            };
            self.library.push(LibraryEntry {
                path,
                frames,
                thumbnail,
            });
        }
    }
}

/// A small rendering of a clip's first non-empty frame: its meshes, and its stamps as
/// displaced height fields.
fn thumbnail(ctx: &egui::Context, path: &Path, clip: &FeatureClip) -> Option<egui::TextureHandle> {
    use stf_core::clip::FrameRep;
    let frame = clip.frames.iter().find(|f| !f.parts.is_empty())?;
    let mut meshes = Vec::new();
    for part in &frame.parts {
        match &part.rep {
            FrameRep::Mesh(m) => meshes.push(m.clone()),
            FrameRep::Stamp(s) => {
                let (nx, ny) = (s.nx as usize, s.ny as usize);
                let grid = s.grid();
                let mut m = TriMesh::default();
                let idx = |i: usize, j: usize| (j * nx + i) as u32;
                for j in 0..ny {
                    for i in 0..nx {
                        let c = grid.center(i, j);
                        let k = j * nx + i;
                        let d = s.displacement.get(k).copied().unwrap_or_default();
                        let h = s.height.get(k).copied().unwrap_or_default();
                        let local = Vec3::new(c.x + d[0], c.y + d[1], h + d[2]);
                        m.positions.push(
                            s.origin
                                + local.x * s.tangent_u
                                + local.y * s.tangent_v
                                + local.z * s.normal,
                        );
                    }
                }
                for j in 0..ny.saturating_sub(1) {
                    for i in 0..nx.saturating_sub(1) {
                        let cov = |a: usize, b: usize| {
                            s.coverage.get(b * nx + a).copied().unwrap_or(false)
                        };
                        if cov(i, j) && cov(i + 1, j) && cov(i, j + 1) && cov(i + 1, j + 1) {
                            m.triangles
                                .push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
                            m.triangles
                                .push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
                        }
                    }
                }
                meshes.push(m);
            }
        }
    }
    let bbox = meshes
        .iter()
        .fold(Aabb::EMPTY, |b, m| b.union(m.bounding_box()));
    let layers: Vec<stf_core::preview::Layer> = meshes
        .iter()
        .map(|m| stf_core::preview::Layer {
            mesh: m,
            colour: Vec3::new(0.55, 0.68, 0.85),
        })
        .collect();
    let view = stf_core::preview::View::framing(bbox, -50.0, 30.0);
    let img = stf_core::preview::render(&layers, &view, 96, 72);
    let color = egui::ColorImage::from_rgb([img.width, img.height], &img.rgb);
    Some(ctx.load_texture(
        path.display().to_string(),
        color,
        egui::TextureOptions::LINEAR,
    ))
}

impl eframe::App for EditorApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        let started = Instant::now();
        self.poll_jobs(&ctx);
        self.shortcuts(&ctx);
        if ctx.input(|i| i.viewport().close_requested()) && !self.allow_close && self.doc.is_dirty()
        {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.modal = Some(Modal::Discard(Then::Close));
        }
        self.tick(&ctx);
        self.update_current();
        self.update_prepared();
        self.update_scene();
        if !self.framed && self.bbox.min.is_finite() {
            self.camera.frame_box(self.bbox.min, self.bbox.max);
            self.framed = true;
        }

        egui::Panel::top("menu").show(ui, |ui| self.menu_bar(ui, &ctx));
        egui::Panel::bottom("timeline")
            .resizable(false)
            .show(ui, |ui| self.timeline(ui));
        egui::Panel::left("detection")
            .default_size(250.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.detection_panel(ui));
            });
        egui::Panel::right("features")
            .default_size(300.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    self.features_panel(ui, &ctx);
                    ui.separator();
                    self.paste_panel(ui);
                });
            });
        let has_gpu = frame.wgpu_render_state().is_some();
        egui::CentralPanel::default().show(ui, |ui| self.viewport(ui, has_gpu));
        self.modals(&ctx);
        self.autosave();
        if self.jobs.load.is_some()
            || self.jobs.extract.is_some()
            || !self.jobs.copies.is_empty()
            || self.jobs.export.is_some()
        {
            ctx.request_repaint_after(std::time::Duration::from_millis(50));
        }
        self.frame_times.push(started.elapsed().as_secs_f64() * 1e3);
        if self.frame_times.len() > 240 {
            self.frame_times.remove(0);
        }
    }

    fn on_exit(&mut self) {
        // A clean exit with nothing unsaved leaves no recovery file behind.
        if !self.doc.is_dirty() {
            if let Some(r) = &self.recovery {
                let _ = std::fs::remove_file(r);
            }
        }
    }
}

impl EditorApp {
    fn shortcuts(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        // Redo first: Ctrl+Z also matches Ctrl+Shift+Z.
        let (redo, undo, redo_y, save, space, left, right, f) = ctx.input_mut(|i| {
            (
                i.consume_key(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z),
                i.consume_key(Modifiers::COMMAND, Key::Z),
                i.consume_key(Modifiers::COMMAND, Key::Y),
                i.consume_key(Modifiers::COMMAND, Key::S),
                i.consume_key(Modifiers::NONE, Key::Space),
                i.consume_key(Modifiers::NONE, Key::ArrowLeft),
                i.consume_key(Modifiers::NONE, Key::ArrowRight),
                i.consume_key(Modifiers::NONE, Key::F),
            )
        });
        if redo || redo_y {
            self.redo();
        } else if undo {
            self.undo();
        }
        if save {
            let p = PathBuf::from(&self.paths.save);
            self.save(&p);
        }
        if space {
            self.playing = !self.playing;
        }
        if left {
            self.step(-1);
        }
        if right {
            self.step(1);
        }
        if f {
            self.camera.frame_box(self.bbox.min, self.bbox.max);
        }
    }

    pub fn step(&mut self, d: i64) {
        let n = self.frame_count() as i64;
        if n == 0 {
            return;
        }
        let t = self.t as i64 + d;
        self.t = if self.looping {
            t.rem_euclid(n)
        } else {
            t.clamp(0, n - 1)
        } as usize;
    }

    fn tick(&mut self, ctx: &egui::Context) {
        if !self.playing || self.frame_count() == 0 {
            return;
        }
        let now = ctx.input(|i| i.time);
        let period = 1.0 / self.fps.clamp(1.0, 120.0) as f64;
        if now - self.play_clock >= period {
            self.play_clock = now;
            if !self.looping && self.t + 1 >= self.frame_count() {
                self.playing = false;
            } else {
                self.step(1);
            }
        }
        ctx.request_repaint();
    }

    fn menu_bar(&mut self, ui: &mut egui::Ui, ctx: &egui::Context) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("New on the demo").clicked() {
                    self.guarded(ctx, Then::Demo);
                    ui.close();
                }
                ui.horizontal(|ui| {
                    let (r, size, z, n) = &mut self.paths.plane;
                    ui.add(egui::DragValue::new(r).range(2..=1024).prefix("res "));
                    ui.add(
                        egui::DragValue::new(size)
                            .range(0.01..=1000.0)
                            .speed(0.05)
                            .prefix("size ")
                            .suffix(" m"),
                    );
                    ui.add(egui::DragValue::new(z).speed(0.01).prefix("z "));
                    ui.add(egui::DragValue::new(n).range(1..=10_000).prefix("frames "));
                    if ui.button("New on a plane").clicked() {
                        let (resolution, size, z, frames) = self.paths.plane;
                        let spec = SequenceSpec {
                            path: None,
                            generate: Some(Procedural::Plane {
                                resolution,
                                size,
                                origin: Vec3::new(0.0, 0.0, z),
                                frames,
                            }),
                            frames: None,
                            weld: None,
                            repeat: None,
                            paint: Vec::new(),
                        };
                        self.guarded(ctx, Then::Target(spec));
                        ui.close();
                    }
                });
                ui.horizontal(|ui| {
                    ui.add(
                        egui::TextEdit::singleline(&mut self.paths.open)
                            .hint_text("sequence or project.json")
                            .desired_width(220.0),
                    );
                    if ui.button("Open").clicked() {
                        let p = PathBuf::from(&self.paths.open);
                        self.guarded(ctx, Then::Open(p));
                        ui.close();
                    }
                });
                ui.separator();
                ui.horizontal(|ui| {
                    ui.add(
                        egui::TextEdit::singleline(&mut self.paths.save)
                            .hint_text("project.json")
                            .desired_width(220.0),
                    );
                    if ui.button("Save project").clicked() {
                        let p = PathBuf::from(&self.paths.save);
                        self.save(&p);
                        ui.close();
                    }
                });
                ui.horizontal(|ui| {
                    ui.add(
                        egui::TextEdit::singleline(&mut self.paths.export)
                            .hint_text("output folder")
                            .desired_width(220.0),
                    );
                    if ui.button("Export frames").clicked() {
                        let p = PathBuf::from(&self.paths.export);
                        self.export_frames(ctx, &p);
                        ui.close();
                    }
                });
                ui.separator();
                if ui.button("Quit").clicked() {
                    self.guarded(ctx, Then::Close);
                    ui.close();
                }
            });
            ui.menu_button("Edit", |ui| {
                let u = self
                    .doc
                    .undo_label()
                    .map(|l| format!("Undo {l}"))
                    .unwrap_or("Undo".into());
                if ui
                    .add_enabled(self.doc.can_undo(), egui::Button::new(u))
                    .clicked()
                {
                    self.undo();
                    ui.close();
                }
                let r = self
                    .doc
                    .redo_label()
                    .map(|l| format!("Redo {l}"))
                    .unwrap_or("Redo".into());
                if ui
                    .add_enabled(self.doc.can_redo(), egui::Button::new(r))
                    .clicked()
                {
                    self.redo();
                    ui.close();
                }
            });
            ui.separator();
            ui.label(format!(
                "{}{}",
                self.doc
                    .path
                    .as_ref()
                    .map_or("untitled".to_string(), |p| p.display().to_string()),
                if self.doc.is_dirty() { " *" } else { "" }
            ));
            ui.separator();
            ui.label(&self.status);
        });
    }

    fn detection_panel(&mut self, ui: &mut egui::Ui) {
        ui.heading("Detection");
        let mut d = self.doc.project.extract.detect.clone();
        ui.add(egui::Slider::new(&mut d.beta, 0..=200).text("β steps"));
        ui.add(egui::Slider::new(&mut d.lambda, 0.0..=1.0).text("λ"));
        ui.add(
            egui::Slider::new(&mut d.gamma, 0.0..=100.0)
                .text("γ")
                .logarithmic(true),
        );
        ui.horizontal(|ui| {
            ui.radio_value(&mut d.mode, ThresholdMode::Signed, "signed");
            ui.radio_value(&mut d.mode, ThresholdMode::Magnitude, "|curv|");
        });
        ui.label("Morphology, in order:");
        let mut remove = None;
        for (k, op) in d.morphology.iter().enumerate() {
            ui.horizontal(|ui| {
                ui.label(format!("{}. {op}", k + 1));
                if ui.small_button("x").on_hover_text("remove").clicked() {
                    remove = Some(k);
                }
            });
        }
        if let Some(k) = remove {
            d.morphology.remove(k);
        }
        ui.horizontal(|ui| {
            let names = ["erode", "dilate", "open", "close"];
            egui::ComboBox::from_id_salt("morph kind")
                .selected_text(names[self.morph_kind.min(3)])
                .show_ui(ui, |ui| {
                    for (i, n) in names.iter().enumerate() {
                        ui.selectable_value(&mut self.morph_kind, i, *n);
                    }
                });
            ui.add(
                egui::DragValue::new(&mut self.morph_order)
                    .range(1..=20)
                    .prefix("k "),
            );
            if ui.button("Add").clicked() {
                let k = self.morph_order;
                d.morphology.push(match self.morph_kind {
                    0 => MorphOp::Erode(k),
                    1 => MorphOp::Dilate(k),
                    2 => MorphOp::Open(k),
                    _ => MorphOp::Close(k),
                });
            }
        });
        if d != self.doc.project.extract.detect {
            self.edit("detection parameters", |p| p.extract.detect = d);
        }
        ui.label(format!("current frame: {:.1} ms", self.last_detect_ms));
        if let Some(job) = &self.jobs.extract {
            ui.add(egui::ProgressBar::new(job.fraction()).text("extracting the sequence"));
        } else if let Some(f) = &self.features {
            ui.label(format!("{} features", f.features.len()));
        }
        ui.separator();
        ui.heading("Paint");
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.tool, Tool::Paint, "Brush");
            ui.radio_value(&mut self.brush_mode, PaintMode::Add, "add");
            ui.radio_value(&mut self.brush_mode, PaintMode::Remove, "remove");
        });
        let diag = if self.bbox.min.is_finite() {
            self.bbox.diagonal().max(1e-3)
        } else {
            1.0
        };
        ui.add(egui::Slider::new(&mut self.brush_radius, 0.001 * diag..=0.2 * diag).text("radius"));
        ui.label(format!("{} strokes", self.doc.project.paint.len()));
        if ui.button("Reset detection").clicked() {
            self.edit("reset detection", |p| {
                p.extract = ExtractParams::default();
                p.paint.clear();
            });
        }
        ui.separator();
        ui.heading("View");
        ui.horizontal(|ui| {
            ui.radio_value(&mut self.color_mode, ColorMode::Curvature, "curvature");
            ui.radio_value(&mut self.color_mode, ColorMode::Region, "region");
            ui.radio_value(&mut self.color_mode, ColorMode::Features, "features");
        });
        ui.checkbox(&mut self.show_edits, "show the edited result");
        if ui.button("Frame all (F)").clicked() {
            self.camera.frame_box(self.bbox.min, self.bbox.max);
        }
    }

    fn features_panel(&mut self, ui: &mut egui::Ui, ctx: &egui::Context) {
        ui.heading("Features");
        let Some(set) = self.features.clone() else {
            ui.label("extracting…");
            return;
        };
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.tool, Tool::Select, "Pick");
            if ui.button("Copy").clicked() {
                self.copy_selection();
            }
            if ui.button("Cut").clicked() {
                self.cut_selection();
            }
            if ui.button("Clear").clicked() {
                self.selection.clear();
            }
        });
        egui::ScrollArea::vertical()
            .id_salt("feature list")
            .max_height(220.0)
            .show(ui, |ui| {
                let multi = ui.input(|i| i.modifiers.command || i.modifiers.shift);
                for f in &set.features {
                    let closed = f.frames.iter().filter(|ff| ff.closed).count();
                    let text = format!(
                        "#{} frames {}–{} ({} mesh, {} stamp)",
                        f.id,
                        f.start(),
                        f.end(),
                        closed,
                        f.frames.len() - closed
                    );
                    let on = self.selection.contains(&f.id);
                    if ui.selectable_label(on, text).clicked() {
                        toggle(&mut self.selection, f.id, multi);
                        if let Some(s) = self.selection.first() {
                            if let Some(ft) = set.features.iter().find(|x| x.id == *s) {
                                if ft.at(self.t).is_none() {
                                    self.t = ft.start();
                                }
                            }
                        }
                    }
                }
            });
        ui.horizontal(|ui| {
            ui.add(
                egui::TextEdit::singleline(&mut self.paths.clip)
                    .hint_text("clip.stf")
                    .desired_width(150.0),
            );
            if ui.button("Export clip").clicked() {
                let p = PathBuf::from(&self.paths.clip);
                self.export_clip(&p);
            }
            if ui.button("Import clip").clicked() {
                let p = PathBuf::from(&self.paths.clip);
                self.import_clip(&p);
            }
        });
        ui.collapsing("Clip library", |ui| {
            ui.horizontal(|ui| {
                ui.add(
                    egui::TextEdit::singleline(&mut self.paths.library)
                        .hint_text("folder")
                        .desired_width(150.0),
                );
                if ui.button("Refresh").clicked() {
                    self.refresh_library(ctx);
                }
            });
            let mut import = None;
            for e in &self.library {
                ui.horizontal(|ui| {
                    if let Some(t) = &e.thumbnail {
                        ui.image(t);
                    }
                    let name = e
                        .path
                        .file_name()
                        .map(|n| n.to_string_lossy().to_string())
                        .unwrap_or_default();
                    if ui.button(format!("{name} ({} frames)", e.frames)).clicked() {
                        import = Some(e.path.clone());
                    }
                });
            }
            if let Some(p) = import {
                self.import_clip(&p);
            }
        });
    }

    fn paste_panel(&mut self, ui: &mut egui::Ui) {
        ui.heading("Paste");
        let ready = self.current_clip.as_ref().map(|c| {
            (
                c.clone(),
                self.clips
                    .contains_key(&clip_key(c, &extraction_key(&self.doc.project))),
            )
        });
        match &ready {
            Some((ClipRef::Features { features, .. }, ok)) => {
                ui.label(format!(
                    "clip: features {features:?}{}",
                    if *ok { "" } else { " (copying…)" }
                ));
            }
            Some((ClipRef::File(p), _)) => {
                ui.label(format!("clip: {}", p.display()));
            }
            None => {
                ui.label("no clip: pick features and Copy, or import one");
            }
        }
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.tool, Tool::Place, "Place (click the surface)");
            if ui.button("Paste in place").clicked() {
                self.paste_at(None);
            }
        });
        let pastes = self.paste_indices();
        for (k, _) in pastes.iter().enumerate() {
            let on = self.selected_op == Some(k);
            ui.horizontal(|ui| {
                if ui
                    .selectable_label(on, format!("paste {}", k + 1))
                    .clicked()
                {
                    self.selected_op = Some(k);
                }
            });
        }
        let cuts = self.doc.project.operations.len() - pastes.len();
        if cuts > 0 {
            ui.label(format!(
                "{cuts} cut operation{}",
                if cuts > 1 { "s" } else { "" }
            ));
        }
        let Some(k) = self.selected_op.filter(|&k| k < pastes.len()) else {
            return;
        };
        let op = pastes[k];
        let Some(Operation::Paste { edit, .. }) = self.doc.project.operations.get(op) else {
            return;
        };
        let mut e = (**edit).clone();
        let clip = self.clip_of(op);
        let anchor = clip.as_ref().map_or(Vec3::ZERO, |c| c.anchor());
        let mut at = e.at.unwrap_or(anchor);
        egui::Grid::new("edit").num_columns(2).show(ui, |ui| {
            ui.label("position");
            vec3_edit(ui, &mut at, 0.005);
            ui.end_row();
            ui.label("rotation °");
            vec3_edit(ui, &mut e.rotate_deg, 1.0);
            ui.end_row();
            ui.label("scale");
            vec3_edit(ui, &mut e.scale, 0.01);
            ui.end_row();
            ui.label("first frame");
            ui.add(egui::DragValue::new(&mut e.frame).range(-10_000..=10_000));
            ui.end_row();
            ui.label("time scale");
            ui.add(
                egui::DragValue::new(&mut e.time_scale)
                    .speed(0.01)
                    .range(0.05..=20.0),
            );
            ui.end_row();
            ui.label("fade in / out");
            ui.horizontal(|ui| {
                ui.add(egui::DragValue::new(&mut e.fade_in).range(0..=1000));
                ui.add(egui::DragValue::new(&mut e.fade_out).range(0..=1000));
            });
            ui.end_row();
        });
        if e.at.is_some() || at != anchor {
            e.at = Some(at);
        }
        // Keys at the clip time of the current frame.
        let u = clip
            .as_ref()
            .and_then(|c| e.at_frame(c, self.t as i64))
            .map(|a| a.u);
        ui.horizontal(|ui| {
            ui.label("key at this frame:");
            ui.add_enabled_ui(u.is_some(), |ui| {
                let u = u.unwrap_or(0.0);
                fn key<T>(time: f32, value: T) -> EditKey<T> {
                    EditKey {
                        time,
                        value,
                        interpolation: Interpolation::Smooth,
                    }
                }
                if ui.button("move").clicked() {
                    upsert(&mut e.keyframes.translation, key(u, Vec3::ZERO));
                }
                if ui.button("rotation").clicked() {
                    upsert(&mut e.keyframes.rotate_deg, key(u, Vec3::ZERO));
                }
                if ui.button("scale").clicked() {
                    upsert(&mut e.keyframes.scale, key(u, Vec3::ONE));
                }
                if ui.button("fade").clicked() {
                    upsert(&mut e.keyframes.fade, key(u, 1.0));
                }
            });
        });
        let k = &mut e.keyframes;
        let mut clear = false;
        ui.label(format!(
            "keys: move {}, rotation {}, scale {}, fade {}; trajectory points {}",
            k.translation.len(),
            k.rotate_deg.len(),
            k.scale.len(),
            k.fade.len(),
            e.trajectory.len()
        ));
        for key in &mut k.translation {
            ui.horizontal(|ui| {
                ui.label(format!("move @{:.1}", key.time));
                vec3_edit(ui, &mut key.value, 0.005);
            });
        }
        for key in &mut k.fade {
            ui.horizontal(|ui| {
                ui.label(format!("fade @{:.1}", key.time));
                ui.add(egui::Slider::new(&mut key.value, 0.0..=1.0));
            });
        }
        ui.horizontal(|ui| {
            if ui.button("Clear keys and trajectory").clicked() {
                clear = true;
            }
            if ui.button("Delete paste").clicked() {
                self.edit("delete paste", |p| {
                    p.operations.remove(op);
                });
                self.clamp_selection();
            }
        });
        if clear {
            e.keyframes = Default::default();
            e.trajectory.clear();
        }
        if let Some(Operation::Paste { edit, .. }) = self.doc.project.operations.get(op) {
            if **edit != e {
                self.edit("edit paste", |p| {
                    if let Some(Operation::Paste { edit, .. }) = p.operations.get_mut(op) {
                        **edit = e;
                    }
                });
            }
        }
    }

    fn clip_of(&self, op: usize) -> Option<Arc<FeatureClip>> {
        let Some(Operation::Paste { clip, .. }) = self.doc.project.operations.get(op) else {
            return None;
        };
        self.clips
            .get(&clip_key(clip, &extraction_key(&self.doc.project)))
            .cloned()
    }

    fn timeline(&mut self, ui: &mut egui::Ui) {
        let n = self.frame_count();
        ui.horizontal(|ui| {
            if ui
                .button(if self.playing { "Pause" } else { "Play" })
                .clicked()
            {
                self.playing = !self.playing;
            }
            if ui.button("<").on_hover_text("previous frame").clicked() {
                self.step(-1);
            }
            if ui.button(">").on_hover_text("next frame").clicked() {
                self.step(1);
            }
            ui.checkbox(&mut self.looping, "loop");
            ui.add(
                egui::DragValue::new(&mut self.fps)
                    .range(1.0..=120.0)
                    .suffix(" fps"),
            );
            let mut t = self.t;
            ui.add(egui::Slider::new(&mut t, 0..=n.saturating_sub(1)).text("frame"));
            self.t = t;
            if let Some(job) = &self.jobs.load {
                ui.add(
                    egui::ProgressBar::new(job.fraction())
                        .text(job.label.clone())
                        .desired_width(200.0),
                );
            }
            if let Some(job) = &self.jobs.export {
                ui.add(
                    egui::ProgressBar::new(job.fraction())
                        .text("exporting")
                        .desired_width(200.0),
                );
                if ui.button("Cancel export").clicked() {
                    job.cancel.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            }
        });
        // The track: frame ticks, the selected feature's range, the pastes as bars.
        let rows = 1 + self.paste_indices().len();
        let height = 18.0 * rows as f32 + 8.0;
        let (rect, response) = ui.allocate_exact_size(
            egui::vec2(ui.available_width(), height),
            Sense::click_and_drag(),
        );
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 2.0, Color32::from_gray(30));
        if n == 0 {
            return;
        }
        let x_of = |t: f32| rect.min.x + (t + 0.5) / n as f32 * rect.width();
        let t_of = |x: f32| ((x - rect.min.x) / rect.width() * n as f32 - 0.5).round() as i64;
        for t in (0..n).step_by(if n > 100 { 10 } else { 5 }) {
            painter.line_segment(
                [
                    Pos2::new(x_of(t as f32), rect.min.y),
                    Pos2::new(x_of(t as f32), rect.min.y + 4.0),
                ],
                Stroke::new(1.0, Color32::GRAY),
            );
        }
        if let Some(set) = &self.features {
            for f in set
                .features
                .iter()
                .filter(|f| self.selection.contains(&f.id))
            {
                let r = Rect::from_x_y_ranges(
                    x_of(f.start() as f32 - 0.5)..=x_of(f.end() as f32 + 0.5),
                    rect.min.y + 5.0..=rect.min.y + 17.0,
                );
                painter.rect_filled(r, 2.0, Color32::from_rgb(200, 170, 30));
            }
        }
        let pastes = self.paste_indices();
        let mut change: Option<(usize, i64, f32)> = None;
        for (k, &op) in pastes.iter().enumerate() {
            let (Some(Operation::Paste { edit, .. }), Some(clip)) =
                (self.doc.project.operations.get(op), self.clip_of(op))
            else {
                continue;
            };
            let len = clip.len() as f32 * edit.time_scale;
            let y = rect.min.y + 22.0 + 18.0 * k as f32;
            let bar = Rect::from_x_y_ranges(
                x_of(edit.frame as f32 - 0.5)..=x_of(edit.frame as f32 + len - 0.5),
                y..=y + 14.0,
            );
            let on = self.selected_op == Some(k);
            painter.rect_filled(
                bar,
                3.0,
                if on {
                    Color32::from_rgb(90, 150, 230)
                } else {
                    Color32::from_rgb(60, 100, 160)
                },
            );
            let id = ui.scope_id().with(("paste bar", k));
            let body = ui.interact(
                bar.shrink2(egui::vec2(6.0, 0.0)),
                id,
                Sense::click_and_drag(),
            );
            let handle = ui.interact(
                Rect::from_x_y_ranges(bar.max.x - 6.0..=bar.max.x + 2.0, bar.y_range()),
                id.with("end"),
                Sense::drag(),
            );
            if body.clicked() || body.drag_started() {
                self.selected_op = Some(k);
            }
            if body.dragged() {
                let frame =
                    edit.frame + (body.drag_delta().x / rect.width() * n as f32).round() as i64;
                if frame != edit.frame {
                    change = Some((op, frame, edit.time_scale));
                }
            }
            if handle.dragged() {
                if let Some(p) = handle.interact_pointer_pos() {
                    let end = t_of(p.x) as f32 + 0.5;
                    let scale =
                        ((end - edit.frame as f32) / clip.len().max(1) as f32).clamp(0.05, 20.0);
                    change = Some((op, edit.frame, (scale * 20.0).round() / 20.0));
                }
            }
        }
        if let Some((op, frame, scale)) = change {
            self.edit("retime paste", |p| {
                if let Some(Operation::Paste { edit, .. }) = p.operations.get_mut(op) {
                    edit.frame = frame;
                    edit.time_scale = scale;
                }
            });
        }
        let x = x_of(self.t as f32);
        painter.line_segment(
            [Pos2::new(x, rect.min.y), Pos2::new(x, rect.max.y)],
            Stroke::new(2.0, Color32::WHITE),
        );
        if (response.clicked() || response.dragged()) && change.is_none() {
            if let Some(p) = response.interact_pointer_pos() {
                if p.y < rect.min.y + 20.0 || pastes.is_empty() {
                    self.t = t_of(p.x).clamp(0, n as i64 - 1) as usize;
                }
            }
        }
    }

    fn viewport(&mut self, ui: &mut egui::Ui, has_gpu: bool) {
        let size = ui.available_size();
        let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
        self.viewport_rect = rect;

        let painter = ui.painter_at(rect);
        if has_gpu {
            let ppp = ui.pixels_per_point();
            let cb = ViewportCallback {
                view_proj: self.camera.view_proj(rect.aspect_ratio()),
                eye_dir: (self.camera.eye() - self.camera.target).normalize_or_zero(),
                size_px: [
                    (rect.width() * ppp).round() as u32,
                    (rect.height() * ppp).round() as u32,
                ],
                scene: self.scene.clone(),
            };
            painter.add(egui_wgpu::Callback::new_paint_callback(rect, cb));
        } else {
            painter.rect_filled(rect, 0.0, Color32::from_gray(32));
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "no wgpu device: the 3D view is off",
                egui::FontId::proportional(16.0),
                Color32::GRAY,
            );
        }
        if self.frames.is_none() {
            let label = self
                .jobs
                .load
                .as_ref()
                .map_or("no sequence".to_string(), |j| {
                    format!("{} {:.0} %", j.label, 100.0 * j.fraction())
                });
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                label,
                egui::FontId::proportional(18.0),
                Color32::WHITE,
            );
            return;
        }
        let overlay_used = self.overlays(ui, rect, &painter, &response);

        // Camera: drag orbits (in the pick tool), right or middle drag pans, wheel zooms.
        if !overlay_used {
            if response.dragged_by(egui::PointerButton::Primary) && self.tool == Tool::Select {
                self.camera.orbit(response.drag_delta());
            }
            if response.dragged_by(egui::PointerButton::Secondary)
                || response.dragged_by(egui::PointerButton::Middle)
            {
                self.camera.pan(response.drag_delta(), rect.height());
            }
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.zoom((scroll * 0.002).exp());
            }
        }
        let pointer = response.interact_pointer_pos();
        let hit = |app: &Self, p: Pos2| -> Option<Vec3> {
            let mesh = app.source_mesh()?;
            let (o, d) = app.camera.ray(rect, p);
            stf_core::feature::ray_hit(mesh, o, d).map(|s| o + d * s)
        };
        match self.tool {
            Tool::Select if response.clicked() && !overlay_used => {
                if let (Some(p), Some(set), Some(mesh)) =
                    (pointer, self.features.clone(), self.source_mesh())
                {
                    let (o, d) = self.camera.ray(rect, p);
                    let picked = stf_core::feature::pick(
                        &set.features,
                        mesh,
                        self.t,
                        stf_core::feature::PickQuery::Ray {
                            origin: o,
                            direction: d,
                        },
                        0.03 * self.bbox.diagonal(),
                    );
                    let multi = ui.input(|i| i.modifiers.command || i.modifiers.shift);
                    match picked {
                        Some(i) => {
                            toggle(&mut self.selection, set.features[i].id, multi);
                            self.status = format!("picked feature {}", set.features[i].id);
                        }
                        None if !multi => self.selection.clear(),
                        None => {}
                    }
                }
            }
            Tool::Paint if response.dragged() || response.clicked() => {
                if let Some(c) = pointer.and_then(|p| hit(self, p)) {
                    let stroke = PaintStroke {
                        frame: self.t,
                        center: c,
                        radius: self.brush_radius,
                        mode: self.brush_mode,
                    };
                    self.edit("paint", |p| p.paint.push(stroke));
                }
            }
            Tool::Place if response.clicked() => {
                if let Some(c) = pointer.and_then(|p| hit(self, p)) {
                    self.paste_at(Some(c));
                    self.tool = Tool::Select;
                }
            }
            _ => {}
        }
        // Legend of the curvature map.
        if self.color_mode == ColorMode::Curvature && !self.showing_edits() {
            let g = self.doc.project.extract.detect.gamma;
            let bar =
                Rect::from_min_size(rect.min + egui::vec2(12.0, 12.0), egui::vec2(160.0, 12.0));
            for i in 0..32 {
                let x = -1.0 + 2.0 * (i as f32 + 0.5) / 32.0;
                let c = scene::diverging(x);
                let r = Rect::from_min_size(
                    bar.min + egui::vec2(bar.width() * i as f32 / 32.0, 0.0),
                    egui::vec2(bar.width() / 32.0 + 0.5, bar.height()),
                );
                painter.rect_filled(
                    r,
                    0.0,
                    Color32::from_rgb(
                        (c[0] * 255.0) as u8,
                        (c[1] * 255.0) as u8,
                        (c[2] * 255.0) as u8,
                    ),
                );
            }
            let font = egui::FontId::proportional(11.0);
            painter.text(
                bar.left_bottom() + egui::vec2(0.0, 2.0),
                egui::Align2::LEFT_TOP,
                format!("{:.0}", -2.0 * g),
                font.clone(),
                Color32::WHITE,
            );
            painter.text(
                bar.center_bottom() + egui::vec2(0.0, 2.0),
                egui::Align2::CENTER_TOP,
                "curvature (1/m)",
                font.clone(),
                Color32::WHITE,
            );
            painter.text(
                bar.right_bottom() + egui::vec2(0.0, 2.0),
                egui::Align2::RIGHT_TOP,
                format!("{:.0}", 2.0 * g),
                font,
                Color32::WHITE,
            );
        }
        let hint = match self.tool {
            Tool::Select => {
                "click: pick a feature (Ctrl: group) · drag: orbit · right drag: pan · wheel: zoom"
            }
            Tool::Paint => "drag: paint the region · right drag: pan · wheel: zoom",
            Tool::Place => "click the surface to place the clip",
        };
        painter.text(
            rect.left_bottom() + egui::vec2(8.0, -8.0),
            egui::Align2::LEFT_BOTTOM,
            hint,
            egui::FontId::proportional(12.0),
            Color32::from_gray(170),
        );
        painter.text(
            rect.right_bottom() - egui::vec2(8.0, 8.0),
            egui::Align2::RIGHT_BOTTOM,
            format!(
                "frame {} / {}",
                self.t,
                self.frame_count().saturating_sub(1)
            ),
            egui::FontId::proportional(13.0),
            Color32::WHITE,
        );
    }

    /// Where the selected paste `op` lands at the current frame (or its first frame when it
    /// does not play now): its point on the surface, the surface normal the clip is turned
    /// to, and the target vertices its stamps move. Cached per paste, frame and edit.
    fn paste_preview(
        &mut self,
        op: usize,
        edit: &ClipEdit,
        clip: &FeatureClip,
    ) -> Option<PastePreview> {
        let plays = edit.at_frame(clip, self.t as i64).is_some();
        let t = if plays {
            self.t
        } else {
            (edit.frame.max(0) as usize).min(self.frame_count().saturating_sub(1))
        };
        if let Some((o, ct, e, p)) = &self.preview {
            if *o == op && *ct == t && e == edit {
                return p.clone();
            }
        }
        let mesh = self.frames.as_ref().and_then(|f| f.0.get(t))?;
        let at_t = if plays { t as i64 } else { edit.frame };
        let made = stf_core::edit::paste_preview(mesh, clip, edit, at_t)
            .ok()
            .flatten()
            .map(|(placement, footprint)| {
                let user = stf_core::edit::clip_edit::rotation_from_deg(edit.rotate_deg);
                let turn = placement.rotation * user.inverse();
                PastePreview {
                    at: placement.at,
                    turn,
                    normal: turn * clip.base().map_or(Vec3::Z, |b| b.normal),
                    footprint: footprint
                        .iter()
                        .step_by((footprint.len() / 3000).max(1))
                        .map(|&v| mesh.positions[v as usize])
                        .collect(),
                }
            });
        self.preview = Some((op, t, edit.clone(), made.clone()));
        made
    }

    fn gizmo_length(&self) -> f32 {
        0.12 * self.bbox.diagonal().max(1e-3)
    }

    /// Where the selected paste's gizmo handles are on screen: the centre, the x, y and z
    /// arrow tips, a point of the ring (on −x−y, away from the other handles) and the
    /// scale square.
    pub fn gizmo_handles(&self) -> Option<[Pos2; 6]> {
        let op = *self.paste_indices().get(self.selected_op?)?;
        let clip = self.clip_of(op)?;
        let Some(Operation::Paste { edit, .. }) = self.doc.project.operations.get(op) else {
            return None;
        };
        let (at, normal) = self.gizmo_frame(op, edit, &clip);
        let (u, v) = plane_axes(normal);
        let (len, rect) = (self.gizmo_length(), self.viewport_rect);
        let p = |x: Vec3| self.camera.project(rect, at + x);
        Some([
            p(Vec3::ZERO)?,
            p(Vec3::X * len)?,
            p(Vec3::Y * len)?,
            p(Vec3::Z * len)?,
            p(RING * len * (-u - v).normalize())?,
            p(SQUARE * len * (u + v).normalize())?,
        ])
    }

    /// The gizmo's centre and the normal its ring turns about: the paste's point on the
    /// surface when it is known (the last preview), else its `at` and z.
    fn gizmo_frame(&self, op: usize, edit: &ClipEdit, clip: &FeatureClip) -> (Vec3, Vec3) {
        match &self.preview {
            Some((o, _, e, Some(p))) if *o == op && e == edit => (p.at, p.normal),
            _ => (edit.at.unwrap_or(clip.anchor()), Vec3::Z),
        }
    }

    /// The selected paste's gizmo and trajectory, drawn over the view; returns whether the
    /// pointer is using one of them.
    fn overlays(
        &mut self,
        ui: &egui::Ui,
        rect: Rect,
        painter: &egui::Painter,
        response: &egui::Response,
    ) -> bool {
        let pastes = self.paste_indices();
        let Some(op) = self.selected_op.and_then(|k| pastes.get(k).copied()) else {
            return false;
        };
        let Some(clip) = self.clip_of(op) else {
            return false;
        };
        let Some(Operation::Paste { edit, .. }) = self.doc.project.operations.get(op) else {
            return false;
        };
        let edit = (**edit).clone();
        // Where the paste lands on the surface now; its footprint as dots.
        let preview = self.paste_preview(op, &edit, &clip);
        if let Some(p) = &preview {
            let dot = Color32::from_rgba_unmultiplied(255, 170, 40, 150);
            for q in &p.footprint {
                if let Some(s) = self.camera.project(rect, *q) {
                    painter.circle_filled(s, 1.5, dot);
                }
            }
        }
        let (at, normal) = self.gizmo_frame(op, &edit, &clip);
        let (ring_u, ring_v) = plane_axes(normal);
        let pointer = ui.input(|i| i.pointer.hover_pos());
        let pressed = ui.input(|i| i.pointer.primary_pressed());
        let down = ui.input(|i| i.pointer.primary_down());
        if !down {
            self.gizmo_drag = None;
            self.trajectory_drag = None;
        }
        let mut used = self.gizmo_drag.is_some() || self.trajectory_drag.is_some();

        // The path of the clip's centre over all its frames, as pasted.
        let mut path = Vec::new();
        for (k, f) in clip.frames.iter().enumerate() {
            let t = edit.frame + (k as f32 * edit.time_scale).round() as i64;
            let Some(e) = edit.at_frame(&clip, t) else {
                continue;
            };
            let b = f.parts.iter().fold(Aabb::EMPTY, |b, p| {
                b.union(match &p.rep {
                    stf_core::clip::FrameRep::Mesh(m) => m.bounding_box(),
                    stf_core::clip::FrameRep::Stamp(s) => Aabb {
                        min: s.origin,
                        max: s.origin,
                    },
                })
            });
            if !b.min.is_finite() {
                continue;
            }
            // Aligned on the surface: the base lands on the preview's point, turned.
            let placement = match (&preview, clip.base()) {
                (Some(p), Some(base)) if edit.align && edit.at.is_some() => Placement {
                    anchor: base.origin,
                    at: p.at,
                    rotation: p.turn * e.placement.rotation,
                    scale: e.placement.scale,
                },
                _ => e.placement,
            };
            let c = placement.target_from_clip(0.5 * (b.min + b.max)) + e.offset;
            path.push((k as u32, c));
        }
        let screen: Vec<(u32, Vec3, Pos2)> = path
            .iter()
            .filter_map(|&(k, c)| self.camera.project(rect, c).map(|s| (k, c, s)))
            .collect();
        for w in screen.windows(2) {
            painter.line_segment(
                [w[0].2, w[1].2],
                Stroke::new(1.5, Color32::from_rgb(120, 220, 255)),
            );
        }
        for &(k, _, s) in &screen {
            let hot = pointer.is_some_and(|p| p.distance(s) < 6.0);
            painter.circle_filled(
                s,
                if hot { 5.0 } else { 3.0 },
                Color32::from_rgb(120, 220, 255),
            );
            if hot && pressed && self.gizmo_drag.is_none() {
                self.trajectory_drag = Some(k);
                used = true;
            }
        }
        if let Some(k) = self.trajectory_drag {
            if let Some(&(_, c, _)) = screen.iter().find(|(q, _, _)| *q == k) {
                let d = self
                    .camera
                    .drag_in_view_plane(rect, c, response.drag_delta());
                if d != Vec3::ZERO {
                    let mut e = edit.clone();
                    let old = stf_core::edit::clip_edit::evaluate(
                        &e.trajectory
                            .iter()
                            .map(|p| EditKey {
                                time: p.frame as f32,
                                value: p.offset,
                                interpolation: Interpolation::Linear,
                            })
                            .collect::<Vec<_>>(),
                        k as f32,
                    )
                    .unwrap_or(Vec3::ZERO);
                    match e.trajectory.iter_mut().find(|p| p.frame == k) {
                        Some(p) => p.offset += d,
                        None => {
                            e.trajectory.push(TrajectoryPoint {
                                frame: k,
                                offset: old + d,
                            });
                            e.trajectory.sort_by_key(|p| p.frame);
                        }
                    }
                    self.edit("trajectory", |p| {
                        if let Some(Operation::Paste { edit, .. }) = p.operations.get_mut(op) {
                            **edit = e;
                        }
                    });
                }
            }
        }

        // A translate gizmo at the paste position: drag an axis to move along it.
        let Some(o) = self.camera.project(rect, at) else {
            return used;
        };
        let len = self.gizmo_length();
        for (axis, dir, color) in [
            (Axis::X, Vec3::X, Color32::from_rgb(230, 70, 70)),
            (Axis::Y, Vec3::Y, Color32::from_rgb(70, 200, 70)),
            (Axis::Z, Vec3::Z, Color32::from_rgb(80, 120, 255)),
        ] {
            let Some(tip) = self.camera.project(rect, at + dir * len) else {
                continue;
            };
            let hot = pointer.is_some_and(|p| distance_to_segment(p, o, tip) < 5.0);
            let width = if hot || self.gizmo_drag == Some(axis) {
                4.0
            } else {
                2.5
            };
            painter.line_segment([o, tip], Stroke::new(width, color));
            painter.circle_filled(tip, 4.0, color);
            if hot && pressed && self.trajectory_drag.is_none() {
                self.gizmo_drag = Some(axis);
                used = true;
            }
            if self.gizmo_drag == Some(axis) {
                let axis2d = tip - o;
                let l2 = axis2d.length_sq().max(1e-6);
                let s = response.drag_delta().dot(axis2d) / l2 * len;
                if s != 0.0 {
                    let new = at + dir * s;
                    self.edit("move paste", |p| {
                        if let Some(Operation::Paste { edit, .. }) = p.operations.get_mut(op) {
                            edit.at = Some(new);
                        }
                    });
                }
            }
        }
        // A ring about the surface normal turns the paste about it (about z when the paste
        // keeps its own orientation).
        let ring: Vec<Pos2> = (0..=48)
            .filter_map(|k| {
                let a = k as f32 / 48.0 * std::f32::consts::TAU;
                self.camera.project(
                    rect,
                    at + RING * len * (a.cos() * ring_u + a.sin() * ring_v),
                )
            })
            .collect();
        let on_ring = pointer.is_some_and(|p| {
            ring.windows(2)
                .any(|w| distance_to_segment(p, w[0], w[1]) < 5.0)
        });
        let ring_color = Color32::from_rgb(240, 200, 60);
        let ring_width = if on_ring || self.gizmo_drag == Some(Axis::TurnZ) {
            3.0
        } else {
            1.5
        };
        painter.add(egui::Shape::line(ring, Stroke::new(ring_width, ring_color)));
        if on_ring && pressed && self.gizmo_drag.is_none() && self.trajectory_drag.is_none() {
            self.gizmo_drag = Some(Axis::TurnZ);
            used = true;
        }
        if self.gizmo_drag == Some(Axis::TurnZ) {
            if let Some(p) = pointer {
                let (a, b) = (p - response.drag_delta() - o, p - o);
                // Screen y points down, so a turn that looks counter-clockwise from above
                // is a negative screen angle; seen from below it flips.
                let from_above = if (self.camera.eye() - at).dot(normal) >= 0.0 {
                    1.0
                } else {
                    -1.0
                };
                let d = -(a.x * b.y - a.y * b.x)
                    .atan2(a.x * b.x + a.y * b.y)
                    .to_degrees()
                    * from_above;
                if d.is_finite() && d != 0.0 {
                    self.edit("turn paste", |p| {
                        if let Some(Operation::Paste { edit, .. }) = p.operations.get_mut(op) {
                            edit.rotate_deg.z += d;
                        }
                    });
                }
            }
        }
        // A square on the diagonal scales it uniformly.
        if let Some(q) = self
            .camera
            .project(rect, at + SQUARE * len * (ring_u + ring_v).normalize())
        {
            let hot = pointer.is_some_and(|p| p.distance(q) < 7.0);
            let r = Rect::from_center_size(q, egui::vec2(9.0, 9.0));
            let active = hot || self.gizmo_drag == Some(Axis::Scale);
            painter.rect_filled(
                r,
                1.0,
                if active {
                    Color32::WHITE
                } else {
                    Color32::LIGHT_GRAY
                },
            );
            if hot && pressed && self.gizmo_drag.is_none() && self.trajectory_drag.is_none() {
                self.gizmo_drag = Some(Axis::Scale);
                used = true;
            }
            if self.gizmo_drag == Some(Axis::Scale) {
                let dir = q - o;
                let f = 1.0 + response.drag_delta().dot(dir) / dir.length_sq().max(1.0);
                if f.is_finite() && f > 0.0 && f != 1.0 {
                    self.edit("scale paste", |p| {
                        if let Some(Operation::Paste { edit, .. }) = p.operations.get_mut(op) {
                            edit.scale =
                                (edit.scale * f).clamp(Vec3::splat(1e-3), Vec3::splat(1e3));
                        }
                    });
                }
            }
        }
        painter.circle_stroke(o, 6.0, Stroke::new(1.5, Color32::WHITE));
        used
    }

    fn modals(&mut self, ctx: &egui::Context) {
        let Some(modal) = self.modal.take() else {
            return;
        };
        let mut keep = true;
        let mut then = None;
        match &modal {
            Modal::Discard(action) => {
                egui::Modal::new(egui::Id::unique("discard")).show(ctx, |ui| {
                    ui.heading("Unsaved changes");
                    ui.label("The project has changes that are not saved.");
                    ui.horizontal(|ui| {
                        if ui.button("Save").clicked() {
                            let p = PathBuf::from(&self.paths.save);
                            self.save(&p);
                            if !self.doc.is_dirty() {
                                then = Some(action.clone());
                            }
                            keep = false;
                        }
                        if ui.button("Discard").clicked() {
                            then = Some(action.clone());
                            keep = false;
                        }
                        if ui.button("Cancel").clicked() {
                            keep = false;
                        }
                    });
                });
            }
            Modal::Recover(path) => {
                egui::Modal::new(egui::Id::unique("recover")).show(ctx, |ui| {
                    ui.heading("Recover unsaved work?");
                    ui.label(format!(
                        "An autosaved project was left at {}.",
                        path.display()
                    ));
                    ui.horizontal(|ui| {
                        if ui.button("Recover").clicked() {
                            match Document::open(path) {
                                Ok(mut d) => {
                                    // Recovered work is unsaved until saved again.
                                    d.path = None;
                                    let p = d.project.clone();
                                    d = Document::new(
                                        crate::app::blank_like(&p),
                                        None,
                                        d.base.clone(),
                                    );
                                    let _ = d.edit("recover", |x| *x = p);
                                    self.doc = d;
                                    self.start_loading(ctx);
                                }
                                Err(e) => self.status = format!("recover: {e}"),
                            }
                            keep = false;
                        }
                        if ui.button("Discard").clicked() {
                            let _ = std::fs::remove_file(path);
                            keep = false;
                        }
                    });
                });
            }
            Modal::Error(e) => {
                egui::Modal::new(egui::Id::unique("error")).show(ctx, |ui| {
                    ui.heading("Error");
                    ui.label(e);
                    if ui.button("OK").clicked() {
                        keep = false;
                    }
                });
            }
        }
        if keep {
            self.modal = Some(modal);
        }
        if let Some(t) = then {
            self.run_then(ctx, t);
        }
    }
}

/// A project with the same target and no edits (the "saved" state of recovered work).
/// A paste as it lands at one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PastePreview {
    /// The point the clip's base lands on.
    pub at: Vec3,
    /// The turn that takes the clip's base normal to the surface's.
    pub turn: glam::Quat,
    /// The surface normal the clip is turned to (its ring turns about it).
    pub normal: Vec3,
    /// Target vertices its stamps move (at most about 3000 shown).
    pub footprint: Vec<Vec3>,
}

pub(crate) fn blank_like(p: &stf_core::project::Project) -> stf_core::project::Project {
    let mut b = p.clone();
    b.operations.clear();
    b.paint.clear();
    b.extract = ExtractParams::default();
    b
}

/// Two unit axes spanning the plane perpendicular to `n` (x and y for z).
fn plane_axes(n: Vec3) -> (Vec3, Vec3) {
    let n = n.normalize_or(Vec3::Z);
    let u = (Vec3::X - Vec3::X.dot(n) * n).normalize_or(Vec3::Y);
    (u, n.cross(u))
}

/// Ring and scale-square distances from the gizmo centre, in arrow lengths.
const RING: f32 = 0.8;
const SQUARE: f32 = 0.6;

/// Why the edited result cannot be produced yet.
enum Unready {
    Waiting(&'static str),
    Failed(String),
}

fn toggle(selection: &mut Vec<stf_core::FeatureId>, id: stf_core::FeatureId, multi: bool) {
    if multi {
        if let Some(k) = selection.iter().position(|&x| x == id) {
            selection.remove(k);
        } else {
            selection.push(id);
        }
    } else {
        selection.clear();
        selection.push(id);
    }
}

fn upsert<T: Copy>(keys: &mut Vec<EditKey<T>>, key: EditKey<T>) {
    match keys.iter_mut().find(|k| (k.time - key.time).abs() < 1e-3) {
        Some(k) => *k = key,
        None => {
            keys.push(key);
            keys.sort_by(|a, b| a.time.total_cmp(&b.time));
        }
    }
}

fn vec3_edit(ui: &mut egui::Ui, v: &mut Vec3, speed: f64) {
    ui.horizontal(|ui| {
        ui.add(egui::DragValue::new(&mut v.x).speed(speed).prefix("x "));
        ui.add(egui::DragValue::new(&mut v.y).speed(speed).prefix("y "));
        ui.add(egui::DragValue::new(&mut v.z).speed(speed).prefix("z "));
    });
}

fn distance_to_segment(p: Pos2, a: Pos2, b: Pos2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_sq().max(1e-6)).clamp(0.0, 1.0);
    p.distance(a + ab * t)
}
