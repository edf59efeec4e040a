//! The editor's state and logic ([`EditorState`], [`Command`], background jobs, the
//! [`Document`] with its undo history) and the window that shows it ([`EditorApp`]: the
//! view state, dialogs, autosave and the frame loop). The panels are in [`crate::ui`].

mod command;
mod document;
mod error;
mod jobs;
mod state;

use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Receiver};
use std::sync::Arc;
use std::time::{Duration, Instant};

use eframe::egui::{self, Rect};
use stf_core::detect::PaintMode;
use stf_core::project::{Procedural, SequenceSpec};

pub use command::{Command, PasteIndex};
pub use document::Document;
pub use error::{EditorError, EditorResult};
pub use jobs::Repaint;
pub use state::{
    default_cache_bytes, kernels_for, EditedFrame, EditorState, JobView, PastePreview,
};

use crate::scene::{self, ColorMode};
use crate::ui::gizmo_ui::Handle;
use crate::viewport::{Camera, SceneData, ViewportResources};

/// How the editor was started.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// A sequence (directory, pattern, file) or a project (`.json`); `None`: the demo.
    pub input: Option<PathBuf>,
    pub backend: stf_gpu::Backend,
    /// The autosave file; `None`: no autosave.
    pub recovery: Option<PathBuf>,
    /// The frame shown first, by its number as the timeline shows it (clamped).
    pub frame: Option<i64>,
    /// The frame cache's budget in bytes (`None`: [`default_cache_bytes`]).
    pub cache_bytes: Option<usize>,
}

/// The built-in demo animation (the `stf demo` splash, 48 frames).
pub fn demo_target() -> SequenceSpec {
    SequenceSpec::generated(Procedural::Drop {
        frames: 48,
        cell: stf_core::synth::DemoDrop::default().cell,
    })
}

/// The document `input` names: a project, a sequence, or the demo.
pub fn document_for(input: Option<&Path>) -> EditorResult<Document> {
    match input {
        None => Ok(Document::on_target(demo_target(), PathBuf::from("."))),
        Some(p) if p.extension().is_some_and(|e| e == "json") => Document::open(p),
        Some(p) => {
            let abs = std::fs::canonicalize(p).map_err(|e| stf_core::Error::io(p, e))?;
            Ok(Document::on_target(
                SequenceSpec::files(abs),
                PathBuf::from("."),
            ))
        }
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

pub(crate) enum Modal {
    /// Unsaved work would be dropped by `then`.
    Discard(Then),
    Recover(PathBuf),
    Error(String),
}

/// What to do once unsaved work is saved or dropped.
#[derive(Clone)]
pub(crate) enum Then {
    Close,
    Open(PathBuf),
    Demo,
    Target(SequenceSpec),
}

/// What a native file dialog was opened for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Dialog {
    Open,
    Save,
    ExportFrames,
    ExportClip,
    ImportClip,
    Library,
    AddSource,
}

pub(crate) struct LibraryEntry {
    pub path: PathBuf,
    pub frames: usize,
    pub thumbnail: Option<egui::TextureHandle>,
}

/// Text fields for paths (typed paths work headless; the "…" buttons open native dialogs).
#[derive(Default)]
pub struct Paths {
    /// A static plane target: resolution, size (m), height (m), frames.
    pub plane: (usize, f32, f32, usize),
    pub open: String,
    pub save: String,
    pub export: String,
    pub clip: String,
    pub library: String,
    /// A sequence to copy features from.
    pub source: String,
}

/// What the scene was built from, to rebuild it only when one of these changes.
#[derive(Debug, Clone, PartialEq)]
struct SceneKey {
    t: usize,
    version: u64,
    color_mode: ColorMode,
    selection: Vec<stf_core::FeatureId>,
    features: Option<usize>,
    detection: Option<usize>,
    edited: bool,
}

/// How far the camera has been framed on the sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Framed {
    No,
    /// On the first frame read (the frames stream in).
    FirstFrame,
    /// On the whole sequence's box.
    Sequence,
}

/// What the window shows beyond the document: camera, tools, playback, text fields.
pub struct View {
    pub camera: Camera,
    framed: Framed,
    /// The camera as framing left it (a different camera was moved by the user).
    framed_camera: Option<Camera>,
    pub color_mode: ColorMode,
    pub show_edits: bool,
    pub tool: Tool,
    pub brush_radius: f32,
    pub brush_mode: PaintMode,
    pub playing: bool,
    pub looping: bool,
    pub fps: f32,
    play_clock: f64,
    pub paths: Paths,
    pub(crate) morph_kind: usize,
    pub(crate) morph_order: usize,
    pub(crate) scene: Arc<SceneData>,
    scene_key: Option<SceneKey>,
    scene_version: u64,
    pub(crate) gizmo_drag: Option<Handle>,
    pub(crate) trajectory_drag: Option<u32>,
    /// Where the 3D view was last laid out (for tests and picking).
    pub viewport_rect: Rect,
    /// Milliseconds per window frame, the last 240.
    pub frame_times: Vec<f64>,
    pub(crate) library: Vec<LibraryEntry>,
    /// The features picked in each source's list, for Copy.
    pub(crate) source_picks: std::collections::BTreeMap<String, Vec<stf_core::FeatureId>>,
}

impl Default for View {
    fn default() -> Self {
        Self {
            camera: Camera::default(),
            framed: Framed::No,
            framed_camera: None,
            color_mode: ColorMode::Curvature,
            show_edits: true,
            tool: Tool::Select,
            brush_radius: 0.03,
            brush_mode: PaintMode::Add,
            playing: false,
            looping: true,
            fps: 24.0,
            play_clock: 0.0,
            paths: Paths {
                plane: (176, 2.0, 0.15, 80),
                save: "project.json".into(),
                export: "edited".into(),
                clip: "clip.stf".into(),
                library: "clips".into(),
                ..Default::default()
            },
            morph_kind: 3,
            morph_order: 2,
            scene: Arc::new(SceneData::default()),
            scene_key: None,
            scene_version: 0,
            gizmo_drag: None,
            trajectory_drag: None,
            viewport_rect: Rect::NOTHING,
            frame_times: Vec::new(),
            library: Vec::new(),
            source_picks: Default::default(),
        }
    }
}

/// The editor window.
pub struct EditorApp {
    pub state: EditorState,
    pub view: View,
    ctx: egui::Context,
    /// Commands the panels sent this frame, carried out at its end.
    commands: Vec<Command>,
    pub(crate) modal: Option<Modal>,
    allow_close: bool,
    recovery: Option<PathBuf>,
    last_autosave: Instant,
    autosaved_version: u64,
    /// How often unsaved work is written to the recovery file.
    pub autosave_every: Duration,
    /// A native dialog's answer: what it was for and the path chosen (`None`: cancelled).
    dialog: Option<(Dialog, Receiver<Option<PathBuf>>)>,
}

impl EditorApp {
    pub fn new(cc: &eframe::CreationContext<'_>, options: Options) -> Self {
        if let Some(rs) = cc.wgpu_render_state.as_ref() {
            let res = ViewportResources::new(&rs.device, rs.target_format);
            rs.renderer.write().callback_resources.insert(res);
        }
        let ctx = cc.egui_ctx.clone();
        let repaint: Repaint = {
            let ctx = ctx.clone();
            Arc::new(move || ctx.request_repaint())
        };
        let (doc, status) = match document_for(options.input.as_deref()) {
            Ok(d) => {
                let opened = options
                    .input
                    .as_ref()
                    .map(|p| format!("opened {}", p.display()));
                (d, opened.unwrap_or_default())
            }
            Err(e) => (
                Document::on_target(demo_target(), PathBuf::from(".")),
                format!("{e}; showing the demo"),
            ),
        };
        let mut state = EditorState::new(
            Document::on_target(demo_target(), PathBuf::from(".")),
            kernels_for(options.backend),
            repaint,
        );
        state.status = status;
        if let Some(b) = options.cache_bytes {
            state.set_cache_budget(b);
        }
        state.load(doc, options.frame);
        let mut app = Self {
            state,
            view: View::default(),
            ctx,
            commands: Vec::new(),
            modal: None,
            allow_close: false,
            recovery: options.recovery.clone(),
            last_autosave: Instant::now(),
            autosaved_version: 0,
            autosave_every: Duration::from_secs(10),
            dialog: None,
        };
        if let Some(r) = &app.recovery {
            if r.is_file() {
                app.modal = Some(Modal::Recover(r.clone()));
            }
        }
        app
    }

    pub(crate) fn ctx(&self) -> &egui::Context {
        &self.ctx
    }

    /// Queues `command` for the end of this frame.
    pub fn send(&mut self, command: Command) {
        self.commands.push(command);
    }

    /// Carries out the queued commands.
    fn run_commands(&mut self) {
        for c in std::mem::take(&mut self.commands) {
            let saved = matches!(c, Command::Save(_));
            match self.state.apply(c) {
                Ok(()) if saved => self.remove_recovery(),
                Ok(()) => {}
                Err(e) if saved => self.modal = Some(Modal::Error(format!("save: {e}"))),
                Err(_) => {}
            }
        }
    }

    /// Whether loading, extraction and copies are done (the screenshot mode waits for it).
    pub fn is_idle(&self) -> bool {
        self.state.is_idle() && self.commands.is_empty()
    }

    /// Whether a dialog is open, and its heading.
    pub fn modal_title(&self) -> Option<&'static str> {
        self.modal.as_ref().map(|m| match m {
            Modal::Discard(_) => "Unsaved changes",
            Modal::Recover(_) => "Recover unsaved work?",
            Modal::Error(_) => "Error",
        })
    }

    /// Saves the project (and drops the recovery file).
    pub fn save(&mut self, path: &Path) {
        self.send(Command::Save(path.to_path_buf()));
        self.run_commands();
    }

    /// Starts a new project on `target` (asking first if that drops unsaved work); a clip
    /// file stays current.
    pub fn new_target(&mut self, target: SequenceSpec) {
        self.guarded(Then::Target(target));
    }

    /// Runs `then` now, or after asking when it would drop unsaved work.
    pub(crate) fn guarded(&mut self, then: Then) {
        if self.state.doc.is_dirty() {
            self.modal = Some(Modal::Discard(then));
        } else {
            self.run_then(then);
        }
    }

    pub(crate) fn run_then(&mut self, then: Then) {
        match then {
            Then::Close => {
                self.allow_close = true;
                self.remove_recovery();
                self.ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
            Then::Open(p) => match document_for(Some(&p)) {
                Ok(d) => self.start(d),
                Err(e) => self.modal = Some(Modal::Error(e.to_string())),
            },
            Then::Demo => self.start(Document::on_target(demo_target(), PathBuf::from("."))),
            Then::Target(spec) => self.start(Document::on_target(spec, PathBuf::from("."))),
        }
    }

    /// Shows `doc`, reading its target.
    pub(crate) fn start(&mut self, doc: Document) {
        self.state.load(doc, None);
        self.view.framed = Framed::No;
        self.view.scene_key = None;
    }

    fn remove_recovery(&self) {
        if let Some(r) = &self.recovery {
            let _ = std::fs::remove_file(r);
        }
    }

    fn autosave(&mut self) {
        let Some(path) = &self.recovery else { return };
        let doc = &self.state.doc;
        if !doc.is_dirty()
            || doc.version == self.autosaved_version
            || self.last_autosave.elapsed() < self.autosave_every
        {
            return;
        }
        self.last_autosave = Instant::now();
        self.autosaved_version = doc.version;
        if let Ok(json) = doc.recovery_json() {
            if let Some(d) = path.parent() {
                let _ = std::fs::create_dir_all(d);
            }
            if let Err(e) = stf_core::io::write_atomic(path, json.as_bytes()) {
                self.state.status = format!("autosave: {e}");
            }
        }
    }

    /// Opens a native file dialog off the UI thread; its answer arrives in a later frame.
    /// Without a desktop portal (headless) it answers `None` and the typed path stays.
    pub(crate) fn open_dialog(&mut self, purpose: Dialog) {
        let (tx, rx) = channel();
        let title = match purpose {
            Dialog::Open => "Open a sequence or project",
            Dialog::Save => "Save the project",
            Dialog::ExportFrames => "Export the edited frames to a new folder",
            Dialog::ExportClip => "Export the clip",
            Dialog::ImportClip => "Import a clip",
            Dialog::Library => "Choose the clip library folder",
            Dialog::AddSource => "Choose a sequence folder to copy features from",
        };
        let spawned = std::thread::Builder::new()
            .name("stf-editor file dialog".into())
            .spawn(move || {
                let d = rfd::AsyncFileDialog::new().set_title(title);
                let picked = pollster::block_on(async move {
                    match purpose {
                        Dialog::Open => {
                            d.add_filter("project or mesh", &["json", "ply", "obj", "glb", "gltf"])
                                .pick_file()
                                .await
                        }
                        Dialog::ImportClip => d.add_filter("clip", &["stf"]).pick_file().await,
                        Dialog::Save => d.add_filter("project", &["json"]).save_file().await,
                        Dialog::ExportClip => d.add_filter("clip", &["stf"]).save_file().await,
                        Dialog::ExportFrames | Dialog::Library | Dialog::AddSource => {
                            d.pick_folder().await
                        }
                    }
                });
                let _ = tx.send(picked.map(|f| f.path().to_path_buf()));
            });
        match spawned {
            Ok(_) => self.dialog = Some((purpose, rx)),
            Err(e) => self.state.status = format!("file dialog: {e}"),
        }
    }

    fn poll_dialog(&mut self) {
        let Some((purpose, rx)) = &self.dialog else {
            return;
        };
        let purpose = *purpose;
        let answer = match rx.try_recv() {
            Ok(a) => a,
            Err(std::sync::mpsc::TryRecvError::Empty) => return,
            Err(std::sync::mpsc::TryRecvError::Disconnected) => None,
        };
        self.dialog = None;
        let Some(path) = answer else {
            return;
        };
        *self.path_text(purpose) = path.display().to_string();
        self.act_on(purpose, path);
    }

    /// The typed path field that `purpose`'s dialog fills in.
    pub(crate) fn path_text(&mut self, purpose: Dialog) -> &mut String {
        let paths = &mut self.view.paths;
        match purpose {
            Dialog::Open => &mut paths.open,
            Dialog::Save => &mut paths.save,
            Dialog::ExportFrames => &mut paths.export,
            Dialog::ExportClip | Dialog::ImportClip => &mut paths.clip,
            Dialog::Library => &mut paths.library,
            Dialog::AddSource => &mut paths.source,
        }
    }

    /// Does what a path is chosen for, typed or from the dialog.
    pub(crate) fn act_on(&mut self, purpose: Dialog, path: PathBuf) {
        match purpose {
            Dialog::Open => self.guarded(Then::Open(path)),
            Dialog::Save => self.save(&path),
            Dialog::ExportFrames => self.send(Command::ExportFrames(path)),
            Dialog::ExportClip => self.send(Command::ExportClip(path)),
            Dialog::ImportClip => self.send(Command::ImportClip(path)),
            Dialog::Library => self.refresh_library(),
            Dialog::AddSource => match std::fs::canonicalize(&path) {
                Ok(abs) => self.send(Command::AddSource(SequenceSpec::files(abs))),
                Err(e) => self.state.status = format!("add source: {}: {e}", path.display()),
            },
        }
    }

    fn tick(&mut self) {
        if !self.view.playing || self.state.frame_count() == 0 {
            return;
        }
        let now = self.ctx.input(|i| i.time);
        let period = 1.0 / self.view.fps.clamp(1.0, 120.0) as f64;
        if now - self.view.play_clock >= period {
            self.view.play_clock = now;
            if !self.view.looping && self.state.t() + 1 >= self.state.frame_count() {
                self.view.playing = false;
            } else {
                self.send(Command::Step {
                    by: 1,
                    wrap: self.view.looping,
                });
            }
        }
        self.ctx.request_repaint();
    }

    /// Whether the view shows the edited result (else the source with its detection).
    pub(crate) fn showing_edits(&self) -> bool {
        self.view.show_edits && self.state.has_edits()
    }

    /// The triangles of the view, rebuilt when what they show changed.
    fn update_scene(&mut self) {
        let t = self.state.t();
        let showing = self.showing_edits();
        let key = SceneKey {
            t,
            version: self.state.doc.version,
            color_mode: self.view.color_mode,
            selection: self.state.selection.clone(),
            features: self.state.features().map(|f| Arc::as_ptr(f) as usize),
            detection: self
                .state
                .detection()
                .map(|d| d as *const stf_core::session::FrameDetection as usize),
            edited: showing,
        };
        if self.view.scene_key.as_ref() == Some(&key) {
            return;
        }
        let bbox = self.state.bbox();
        let data = if showing {
            let Some(f) = self.state.edited_frame() else {
                return;
            };
            let c = vec![[0.55, 0.68, 0.85]; f.mesh.vertex_count()];
            scene::scene_data(self.view.scene_version + 1, &f.mesh, &f.normals, &c, bbox)
        } else {
            let Some(frame) = self.state.source_frame(t) else {
                return;
            };
            let mesh = &frame.mesh;
            let det = self.state.detection();
            let colors = scene::source_colors(
                mesh,
                t,
                self.view.color_mode,
                det.map(|d| &d.detection),
                self.state.doc.project.extract.detect.gamma,
                self.state.features().map(|f| f.as_ref()),
                &self.state.selection,
            );
            let normals = match det {
                Some(d) => d.frame.geometry.normals.clone(),
                None => stf_core::detect::FrameGeometry::build(mesh).normals,
            };
            scene::scene_data(self.view.scene_version + 1, mesh, &normals, &colors, bbox)
        };
        self.view.scene_version += 1;
        self.view.scene = Arc::new(data);
        self.view.scene_key = Some(key);
    }

    /// Reads the clip library's folder: up to 64 clips with thumbnails.
    pub(crate) fn refresh_library(&mut self) {
        self.view.library.clear();
        let dir = PathBuf::from(&self.view.paths.library);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            self.state.status = format!("{}: not a folder", dir.display());
            return;
        };
        let mut paths: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "stf"))
            .collect();
        paths.sort();
        for path in paths.into_iter().take(64) {
            let clip = stf_core::clip::FeatureClip::read(&path).ok();
            let (frames, thumbnail) = match clip {
                Some(c) => (
                    c.len(),
                    crate::ui::features_ui::thumbnail(&self.ctx, &path, &c),
                ),
                None => (0, None),
            };
            self.view.library.push(LibraryEntry {
                path,
                frames,
                thumbnail,
            });
        }
    }
}

impl eframe::App for EditorApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        let started = Instant::now();
        self.poll_dialog();
        if let Some(e) = self.state.alert.take() {
            self.modal = Some(Modal::Error(e.to_string()));
        }
        self.shortcuts();
        if ctx.input(|i| i.viewport().close_requested())
            && !self.allow_close
            && self.state.doc.is_dirty()
        {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.modal = Some(Modal::Discard(Then::Close));
        }
        self.tick();
        let dragging = ctx.input(|i| i.pointer.any_down());
        self.state.update(dragging);
        self.update_scene();
        // Framed on the first frame read, and once more on the whole sequence's box when
        // its extraction brings it, unless the camera was moved in between.
        let bbox = self.state.bbox();
        let whole = self.state.features().is_some();
        let untouched = self.view.framed_camera == Some(self.view.camera);
        let reframe = match self.view.framed {
            Framed::No => true,
            Framed::FirstFrame => whole && untouched,
            Framed::Sequence => false,
        };
        if reframe && bbox.min.is_finite() {
            self.view.camera.frame_box(bbox.min, bbox.max);
            self.view.brush_radius = 0.02 * bbox.diagonal().max(1e-3);
            self.view.framed = if whole {
                Framed::Sequence
            } else {
                Framed::FirstFrame
            };
            self.view.framed_camera = Some(self.view.camera);
        } else if matches!(self.view.framed, Framed::FirstFrame) && whole {
            self.view.framed = Framed::Sequence;
        }

        egui::Panel::top("menu").show(ui, |ui| self.menu_ui(ui));
        egui::Panel::bottom("timeline")
            .resizable(false)
            .show(ui, |ui| self.timeline_ui(ui));
        egui::Panel::left("detection")
            .default_size(250.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.detection_ui(ui));
            });
        egui::Panel::right("features")
            .default_size(300.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    self.features_ui(ui);
                    self.sources_ui(ui);
                    ui.separator();
                    self.paste_ui(ui);
                });
            });
        let has_gpu = frame.wgpu_render_state().is_some();
        egui::CentralPanel::default().show(ui, |ui| self.viewport_ui(ui, has_gpu));
        self.modal_ui(&ctx);
        self.run_commands();
        self.autosave();
        if self.state.wants_update() || self.dialog.is_some() {
            ctx.request_repaint_after(Duration::from_millis(50));
        }
        self.view
            .frame_times
            .push(started.elapsed().as_secs_f64() * 1e3);
        if self.view.frame_times.len() > 240 {
            self.view.frame_times.remove(0);
        }
    }

    fn on_exit(&mut self) {
        // A clean exit with nothing unsaved leaves no recovery file behind.
        if !self.state.doc.is_dirty() {
            self.remove_recovery();
        }
    }
}
