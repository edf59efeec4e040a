//! The editor without its window: the document, the edit session over the target's frames
//! (streamed through a [`FrameCache`] under a byte budget), background jobs, the selection, and the commands that change them. Nothing
//! here draws, so all of it runs (and is tested) on the CPU.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::Vec3;
use stf_core::clip::FeatureClip;
use stf_core::extract::{FeatureSet, FrameSource};
use stf_core::frame_cache::{CacheStats, CachedFrame, FrameCache};
use stf_core::kernels::Kernels;
use stf_core::mesh::Aabb;
use stf_core::project::{ClipRef, Operation, PreparedProject};
use stf_core::session::{
    ClipKey, DetectionTask, EditSession, FeaturesKey, FrameDetection, FramesOutput, SequenceId,
    SharedSource,
};
use stf_core::{ErrorKind, FeatureId, TriMesh};

use super::command::{Command, PasteIndex};
use super::document::Document;
use super::error::{EditorError, EditorResult};
use super::jobs::{self, Copied, Job, Repaint};

mod commands;

/// How long parameters must be still before the whole sequence is extracted again.
const SETTLE: Duration = Duration::from_millis(250);

/// The kernels of `backend`, or the CPU's with a notice when it cannot start.
pub fn kernels_for(backend: stf_gpu::Backend) -> Arc<dyn Kernels> {
    match stf_gpu::kernels(backend) {
        Ok(k) => Arc::from(k),
        Err(e) => {
            log::warn!("{e}; using the CPU");
            Arc::new(stf_core::CpuKernels)
        }
    }
}

/// The frame cache's budget when none is given: a quarter of the memory available now,
/// between 256 MB and 8 GB (1 GB where the machine does not say).
pub fn default_cache_bytes() -> usize {
    let available_kb = std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
        m.lines()
            .find(|l| l.starts_with("MemAvailable:"))
            .and_then(|l| l.split_whitespace().nth(1)?.parse::<usize>().ok())
    });
    match available_kb {
        Some(kb) => (kb * 1024 / 4).clamp(256 << 20, 8 << 30),
        None => 1 << 30,
    }
}

/// A detection being made: for (frame, document version).
type DetectJob = (
    (usize, u64),
    Instant,
    Job<(DetectionTask, stf_core::Result<Arc<FrameDetection>>)>,
);

/// What an edited frame was made for: (frame, document version, clips' generation).
type EditedKey = (usize, u64, u64);

#[derive(Default)]
struct Jobs {
    load: Option<Job<stf_core::Result<SharedSource>>>,
    detect: Option<DetectJob>,
    edited: Option<(EditedKey, Job<stf_core::Result<EditedFrame>>)>,
    preview: Option<(PreviewKey, Job<stf_core::Result<Option<PastePreview>>>)>,
    extract: Option<(FeaturesKey, Job<stf_core::Result<FeatureSet>>)>,
    copy: Option<Job<Copied>>,
    export: Option<(
        std::path::PathBuf,
        Job<stf_core::Result<Vec<std::path::PathBuf>>>,
    )>,
}

/// A background job as the UI shows it.
pub struct JobView<'a> {
    pub label: &'a str,
    pub fraction: f32,
}

/// An edited frame for the view.
pub struct EditedFrame {
    pub mesh: Arc<TriMesh>,
    pub normals: Vec<Vec3>,
}

/// A paste as it lands at one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PastePreview {
    /// The target frame it was made for.
    pub t: usize,
    /// The point the clip's base lands on.
    pub at: Vec3,
    /// The turn that takes the clip's base normal to the surface's.
    pub turn: glam::Quat,
    /// The surface normal the clip is turned to (the gizmo's rings turn about it).
    pub normal: Vec3,
    /// Target vertices its stamps move (at most about 3000 shown).
    pub footprint: Vec<Vec3>,
}

/// What a paste preview was made for: the paste, the frame, the document version and
/// the clips' generation.
type PreviewKey = (PasteIndex, usize, u64, u64);

/// Where a source's features stand.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SourceStatus {
    Extracted,
    /// Not opened, or its extraction failed: not tried again for these parameters.
    Failed,
    /// Neither: its extraction is to run.
    Wanted,
}

/// The state of the editor apart from its window.
pub struct EditorState {
    pub doc: Document,
    /// The target's frames, streamed under the budget and shared with the session and
    /// background jobs.
    frames: Option<Arc<FrameCache>>,
    cache_budget: usize,
    /// The frame the playhead was at before, for the direction of play.
    last_t: usize,
    /// The frame whose read failure the status line shows, said once (not every update,
    /// which would also hide whatever else the status says meanwhile).
    failure_shown: Option<usize>,
    bbox: Aabb,
    session: Option<EditSession>,
    /// The document version the session's project is at.
    synced: Option<u64>,
    kernels: Arc<dyn Kernels>,
    /// Threads for the work a change waits for (the current frame's detection), apart
    /// from rayon's global pool where background extraction runs, so it never queues
    /// behind it.
    interactive: Option<Arc<rayon::ThreadPool>>,
    /// The latest features of the target, kept on screen while newer ones are extracted.
    features: Option<(FeaturesKey, Arc<FeatureSet>)>,
    failed_features: Option<FeaturesKey>,
    /// Sources' extractions that failed, not started again for the same key.
    failed_source_features: Vec<FeaturesKey>,
    /// The parameters whose extraction the user stopped ([`Command::StopExtraction`]).
    stopped_features: Option<FeaturesKey>,
    failed_clips: Vec<ClipKey>,
    current: Option<Arc<FrameDetection>>,
    /// (frame, document version) the current detection was asked for.
    current_for: Option<(usize, u64)>,
    last_detect_ms: f64,
    /// What Copy or Import made, ready to paste.
    pub current_clip: Option<ClipRef>,
    pub selection: Vec<FeatureId>,
    selected_paste: Option<PasteIndex>,
    /// Bumped whenever features or a clip arrive, so previews are remade.
    generation: u64,
    prepared: Option<((u64, u64), Arc<PreparedProject>)>,
    edited: Option<(EditedKey, Arc<EditedFrame>)>,
    failed_edit: Option<EditedKey>,
    preview: Option<(PreviewKey, Option<PastePreview>)>,
    /// The preview that could not be made, and why (it is not started again for the
    /// same key).
    preview_failed: Option<(PreviewKey, String)>,
    jobs: Jobs,
    t: usize,
    /// The last thing that happened, for the status line.
    pub status: String,
    /// An error to show in a dialog (a sequence that cannot be read).
    pub alert: Option<EditorError>,
    last_change: Instant,
    repaint: Repaint,
    /// The frame number to show once the target is read.
    start_frame: Option<i64>,
}

impl EditorState {
    /// A state on `doc` with `kernels`; `repaint` is called from background threads when
    /// they have news. Call [`Self::load`] to read the target.
    pub fn new(doc: Document, kernels: Arc<dyn Kernels>, repaint: Repaint) -> Self {
        Self {
            doc,
            frames: None,
            cache_budget: default_cache_bytes(),
            last_t: 0,
            failure_shown: None,
            bbox: Aabb::EMPTY,
            session: None,
            synced: None,
            kernels,
            interactive: rayon::ThreadPoolBuilder::new()
                .thread_name(|i| format!("stf-editor interactive {i}"))
                .build()
                .ok()
                .map(Arc::new),
            features: None,
            failed_features: None,
            failed_source_features: Vec::new(),
            stopped_features: None,
            failed_clips: Vec::new(),
            current: None,
            current_for: None,
            last_detect_ms: 0.0,
            current_clip: None,
            selection: Vec::new(),
            selected_paste: None,
            generation: 0,
            prepared: None,
            edited: None,
            failed_edit: None,
            preview: None,
            preview_failed: None,
            jobs: Jobs::default(),
            t: 0,
            status: String::new(),
            alert: None,
            last_change: Instant::now(),
            repaint,
            start_frame: None,
        }
    }

    /// Replaces the document and reads its target in the background, showing the frame
    /// the project calls `start` (its number, as [`Self::project_frame`] gives it; clamped)
    /// once it is read. A clip file stays current (copy from one
    /// sequence, paste into another); features of the old target mean nothing here.
    pub fn load(&mut self, doc: Document, start: Option<i64>) {
        let clip = match self.current_clip.take() {
            Some(c @ ClipRef::File(_)) => Some(c),
            _ => None,
        };
        let (kernels, repaint, status, budget) = (
            self.kernels.clone(),
            self.repaint.clone(),
            std::mem::take(&mut self.status),
            self.cache_budget,
        );
        *self = Self::new(doc, kernels, repaint);
        self.cache_budget = budget;
        self.current_clip = clip;
        self.status = status;
        self.start_frame = start;
        match jobs::load(
            &self.doc.project.target,
            &self.doc.base,
            self.kernels.clone(),
            self.repaint.clone(),
        ) {
            Ok(job) => self.jobs.load = Some(job),
            Err(e) => self.alert = Some(e),
        }
    }

    // --- queries ----------------------------------------------------------------------

    pub fn frame_count(&self) -> usize {
        self.frames.as_ref().map_or(0, |f| f.frame_count())
    }

    /// Sets the frame cache's budget in bytes (for the next [`Self::load`]).
    pub fn set_cache_budget(&mut self, bytes: usize) {
        self.cache_budget = bytes;
    }

    /// What the frame cache holds now (`None` before the target is opened).
    pub fn cache_stats(&self) -> Option<CacheStats> {
        self.frames.as_ref().map(|f| f.stats())
    }

    /// Frame `t` (0-based) as the project names frames in pastes and strokes: its number
    /// in the target sequence (version 2 projects) or `t` itself (version 1).
    pub fn project_frame(&self, t: usize) -> i64 {
        match &self.frames {
            Some(f) if self.doc.project.names_frames_by_number() => f.frame_number(t),
            _ => t as i64,
        }
    }

    /// The frame (0-based, clamped to the target) the project calls `n`.
    pub fn frame_of_project_frame(&self, n: i64) -> usize {
        let t = n.saturating_sub(self.project_frame(0)).max(0);
        (t as usize).min(self.frame_count().saturating_sub(1))
    }

    /// The frame shown.
    pub fn t(&self) -> usize {
        self.t
    }

    /// Unedited frame `t` of the target, if the cache holds it (never waits: the cache
    /// reads the frames around the playhead in the background).
    pub fn source_frame(&self, t: usize) -> Option<Arc<CachedFrame>> {
        self.frames.as_ref()?.get(t)
    }

    /// The box of every target frame.
    /// Why frame `t` of the target could not be read, if it could not.
    pub fn frame_failure(&self, t: usize) -> Option<String> {
        self.frames.as_ref().and_then(|f| f.failure(t))
    }

    pub fn bbox(&self) -> Aabb {
        self.bbox
    }

    /// The latest features of the target (perhaps of earlier parameters while new ones
    /// are extracted: [`Self::features_are_current`]).
    pub fn features(&self) -> Option<&Arc<FeatureSet>> {
        self.features.as_ref().map(|(_, f)| f)
    }

    /// The names of the project's source sequences, in order.
    pub fn source_names(&self) -> Vec<String> {
        self.doc.project.sources.keys().cloned().collect()
    }

    /// The features of source `name` under the current parameters, once extracted.
    pub fn source_features(&self, name: &str) -> Option<Arc<FeatureSet>> {
        self.session
            .as_ref()?
            .cached_features(&SequenceId::Source(name.to_string()))
    }

    /// Whether source `name` could not be opened, or its extraction failed under the
    /// current parameters (the status line said why).
    pub fn source_extraction_failed(&self, name: &str) -> bool {
        self.source_status(&SequenceId::Source(name.to_string())) == Some(SourceStatus::Failed)
    }

    /// Where source `seq`'s features stand under the current parameters (`None`: no
    /// session yet).
    fn source_status(&self, seq: &SequenceId) -> Option<SourceStatus> {
        let session = self.session.as_ref()?;
        Some(match session.features_key(seq) {
            // Not opened (the status line said why when the project changed).
            Err(_) => SourceStatus::Failed,
            Ok(k) if self.failed_source_features.contains(&k) => SourceStatus::Failed,
            Ok(_) if session.cached_features(seq).is_some() => SourceStatus::Extracted,
            Ok(_) => SourceStatus::Wanted,
        })
    }

    /// Whether a source's features are still wanted (not extracted, not failed).
    pub fn sources_waiting(&self) -> bool {
        self.source_wanting_features().is_some()
    }

    /// The name of the source whose extraction runs (`None`: none, or the target's).
    pub fn extracting_source(&self) -> Option<&str> {
        match &self.jobs.extract.as_ref()?.0.sequence {
            SequenceId::Source(name) => Some(name),
            SequenceId::Target => None,
        }
    }

    /// The first source whose features are wanted: neither at hand nor failed under the
    /// current parameters.
    fn source_wanting_features(&self) -> Option<SequenceId> {
        self.doc
            .project
            .sources
            .keys()
            .map(|name| SequenceId::Source(name.clone()))
            .find(|seq| self.source_status(seq) == Some(SourceStatus::Wanted))
    }

    /// Whether the user stopped the extraction for the current parameters.
    pub fn extraction_stopped(&self) -> bool {
        let key = self
            .session
            .as_ref()
            .and_then(|s| s.features_key(&SequenceId::Target).ok());
        key.is_some() && self.stopped_features == key
    }

    pub fn features_are_current(&self) -> bool {
        match (&self.session, &self.features) {
            (Some(s), Some((k, _))) => s.features_key(&SequenceId::Target).is_ok_and(|c| c == *k),
            _ => false,
        }
    }

    /// The current frame's latest detection: under the current parameters once
    /// [`Self::detection_is_current`], else under the previous ones while it is redone in
    /// the background.
    pub fn detection(&self) -> Option<&FrameDetection> {
        self.current.as_deref().filter(|c| c.t == self.t)
    }

    /// Whether [`Self::detection`] is of the current frame and parameters.
    pub fn detection_is_current(&self) -> bool {
        self.current_for == Some((self.t, self.doc.version)) && self.detection().is_some()
    }

    /// |R| of the current frame's latest detection ([`Self::detection`]).
    pub fn region_len(&self) -> Option<usize> {
        self.detection().map(|c| c.detection.region.len())
    }

    /// Milliseconds from the last change to the current frame's detection.
    pub fn last_detect_ms(&self) -> f64 {
        self.last_detect_ms
    }

    /// Operation indices of the paste operations, in order.
    pub fn pastes(&self) -> Vec<usize> {
        self.doc
            .project
            .operations
            .iter()
            .enumerate()
            .filter(|(_, op)| matches!(op, Operation::Paste { .. }))
            .map(|(i, _)| i)
            .collect()
    }

    /// How many cut operations the project has.
    pub fn cut_count(&self) -> usize {
        self.doc.project.operations.len() - self.pastes().len()
    }

    pub fn selected_paste(&self) -> Option<PasteIndex> {
        self.selected_paste
    }

    /// Paste `k`'s clip reference and edit.
    pub fn paste(&self, k: PasteIndex) -> Option<(&ClipRef, &stf_core::edit::ClipEdit)> {
        let op = *self.pastes().get(k.0)?;
        match self.doc.project.operations.get(op)? {
            Operation::Paste { clip, edit } => Some((clip, edit)),
            Operation::Cut { .. } => None,
        }
    }

    /// A clip, when it has been copied or read.
    pub fn clip(&self, r: &ClipRef) -> Option<Arc<FeatureClip>> {
        self.session.as_ref()?.cached_clip(r)
    }

    /// Paste `k`'s clip, when it is ready.
    pub fn clip_of(&self, k: PasteIndex) -> Option<Arc<FeatureClip>> {
        self.clip(self.paste(k)?.0)
    }

    /// Whether the edited result is ready to show.
    pub fn has_edits(&self) -> bool {
        !self.doc.project.operations.is_empty() && self.prepared.is_some()
    }

    /// Running jobs, for progress bars: loading, extraction, copy, export.
    pub fn job_views(&self) -> [Option<JobView<'_>>; 4] {
        fn view<T>(j: &Option<Job<T>>) -> Option<JobView<'_>> {
            j.as_ref().map(|j| JobView {
                label: &j.label,
                fraction: j.fraction(),
            })
        }
        [
            view(&self.jobs.load),
            self.jobs.extract.as_ref().map(|(_, j)| JobView {
                label: &j.label,
                fraction: j.fraction(),
            }),
            view(&self.jobs.copy),
            self.jobs.export.as_ref().map(|(_, j)| JobView {
                label: &j.label,
                fraction: j.fraction(),
            }),
        ]
    }

    pub fn is_loading(&self) -> bool {
        self.jobs.load.is_some()
    }

    /// Whether the shown frame is read (or could not be), detected, and, with edits,
    /// edited.
    fn frame_is_ready(&self) -> bool {
        let Some(frames) = &self.frames else {
            return false;
        };
        if frames.failure(self.t).is_some() {
            return true;
        }
        let edited_ready = match &self.prepared {
            Some((k, _)) if !self.doc.project.operations.is_empty() => {
                let key = (self.t, k.0, k.1);
                self.failed_edit == Some(key)
                    || self.edited.as_ref().is_some_and(|(e, _)| *e == key)
            }
            _ => true,
        };
        frames.get(self.t).is_some()
            && self.current_for == Some((self.t, self.doc.version))
            && self.jobs.detect.is_none()
            && edited_ready
    }

    pub fn is_exporting(&self) -> bool {
        self.jobs.export.is_some()
    }

    /// Whether loading, extraction, copies and exports are done (or failed), so the
    /// window can stop polling and the screenshot mode can shoot.
    pub fn is_idle(&self) -> bool {
        let Some(session) = &self.session else {
            return self.jobs.load.is_none();
        };
        let key = session.features_key(&SequenceId::Target).ok();
        self.frame_is_ready()
            && self.jobs.load.is_none()
            && self.jobs.extract.is_none()
            && self.jobs.copy.is_none()
            && self.jobs.export.is_none()
            && self.jobs.preview.is_none()
            && (self.features_are_current()
                || self.failed_features.is_some() && self.failed_features == key
                || self.extraction_stopped())
            // Stopped, the extractions clips wait for do not run.
            && (self.extraction_stopped()
                || self.source_wanting_features().is_none() && self.wanted_clips().is_empty())
    }

    // --- the frame loop ---------------------------------------------------------------

    /// Takes finished jobs' results, brings the session up to the document, starts the
    /// work the current parameters need (the whole sequence's extraction once they have
    /// been still for a moment and `input_busy` is false: no drag in progress) and
    /// detects the current frame.
    pub fn update(&mut self, input_busy: bool) {
        self.poll_jobs();
        self.follow_playhead();
        self.sync_session();
        self.start_work(input_busy);
        self.update_current();
        self.update_prepared();
        self.update_edited();
    }

    /// Turns the frame cache's reader to the shown frame, in the direction of play, and
    /// widens the box to the frames read (the whole sequence's once it is extracted).
    fn follow_playhead(&mut self) {
        let Some(frames) = &self.frames else {
            return;
        };
        let direction = (self.t as i64 - self.last_t as i64).signum();
        frames.set_playhead(self.t, direction);
        self.last_t = self.t;
        let mut bbox = frames.bbox_seen();
        if let Some(f) = self.features() {
            bbox = bbox.union(f.bbox);
        }
        self.bbox = bbox;
        match frames.failure(self.t) {
            Some(e) if self.failure_shown != Some(self.t) => {
                self.status = e;
                self.failure_shown = Some(self.t);
            }
            Some(_) => {}
            None => self.failure_shown = None,
        }
    }

    /// Whether it waits for the parameters to settle (the window should come back).
    pub fn wants_update(&self) -> bool {
        !self.is_idle()
    }

    fn poll_jobs(&mut self) {
        self.take_preview();
        if let Some(r) = self.jobs.load.as_ref().and_then(Job::poll) {
            self.jobs.load = None;
            match r.and_then(|r| r.map_err(EditorError::from)) {
                Ok(source) => self.loaded(source),
                Err(e) => self.alert = Some(e),
            }
        }
        if let Some(r) = self.jobs.extract.as_ref().and_then(|(_, j)| j.poll()) {
            let key = self.jobs.extract.take().map(|(k, _)| k);
            match r.map(|r| (key, r)) {
                Ok((Some(key), Ok(set))) => {
                    let set = Arc::new(set);
                    if let Some(s) = &mut self.session {
                        s.store_features(key.clone(), set.clone());
                    }
                    if key.sequence == SequenceId::Target {
                        self.features = Some((key, set));
                    }
                    self.generation += 1;
                }
                Ok((_, Err(e))) if matches!(e.kind, ErrorKind::Cancelled) => {}
                Ok((Some(key), Err(e))) if key.sequence != SequenceId::Target => {
                    if let SequenceId::Source(name) = &key.sequence {
                        self.status = format!("extraction of source '{name}' failed: {e}");
                    }
                    self.failed_source_features.push(key);
                }
                Ok((key, Err(e))) => {
                    self.status = format!("extraction failed: {e}");
                    self.failed_features = key;
                }
                Ok((None, Ok(_))) => {}
                Err(e) => self.status = e.to_string(),
            }
        }
        if let Some(r) = self.jobs.copy.as_ref().and_then(Job::poll) {
            self.jobs.copy = None;
            match r {
                Ok((task, Ok((clip, set)))) => {
                    if let Some(s) = &mut self.session {
                        s.store_clip(&task, Arc::new(clip), set);
                    }
                    self.generation += 1;
                }
                Ok((task, Err(e))) => {
                    self.status = format!("copy failed: {e}");
                    self.failed_clips.push(task.key);
                }
                Err(e) => self.status = e.to_string(),
            }
        }
        if let Some(r) = self.jobs.export.as_ref().and_then(|(_, j)| j.poll()) {
            let dir = self.jobs.export.take().map(|(d, _)| d).unwrap_or_default();
            self.status = match r {
                Ok(Ok(files)) => format!("exported {} frames to {}", files.len(), dir.display()),
                Ok(Err(e)) if matches!(e.kind, ErrorKind::Cancelled) => "export cancelled".into(),
                Ok(Err(e)) => format!("export: {e}"),
                Err(e) => e.to_string(),
            };
        }
    }

    fn loaded(&mut self, source: SharedSource) {
        // As `frame_of_project_frame`, before the frames are set.
        let first = if self.doc.project.names_frames_by_number() {
            source.frame_number(0)
        } else {
            0
        };
        let last = source.frame_count().saturating_sub(1);
        self.t = self.start_frame.take().map_or(0, |n| {
            usize::try_from(n.saturating_sub(first)).map_or(0, |t| t.min(last))
        });
        self.last_t = self.t;
        let frames = match FrameCache::new(
            source,
            self.cache_budget,
            self.t,
            Some(self.repaint.clone()),
        ) {
            Ok(f) => Arc::new(f),
            Err(e) => {
                self.alert = Some(e.into());
                return;
            }
        };
        let target: SharedSource = frames.clone();
        match EditSession::with_target(self.doc.project.clone(), target, &self.doc.base) {
            Ok(s) => {
                self.session = Some(s);
                self.synced = Some(self.doc.version);
            }
            Err(e) => self.alert = Some(e.into()),
        }
        self.status = format!(
            "opened {} ({} frames)",
            self.doc.project.target.name(),
            frames.frame_count()
        );
        self.frames = Some(frames);
    }

    fn sync_session(&mut self) {
        let Some(session) = &mut self.session else {
            return;
        };
        if self.synced == Some(self.doc.version) {
            return;
        }
        self.synced = Some(self.doc.version);
        if let Err(e) = session.set_project(self.doc.project.clone()) {
            self.status = format!("project: {e}");
        }
        // Back to parameters seen before (an undo): their features are at hand.
        if let (Ok(key), Some(set)) = (
            session.features_key(&SequenceId::Target),
            session.cached_features(&SequenceId::Target),
        ) {
            if self.features.as_ref().is_none_or(|(k, _)| *k != key) {
                self.features = Some((key, set));
                self.generation += 1;
            }
        }
    }

    /// The clips the pastes and the current clip need that are neither at hand nor failed.
    fn wanted_clips(&self) -> Vec<ClipRef> {
        let Some(session) = &self.session else {
            return Vec::new();
        };
        self.doc
            .project
            .operations
            .iter()
            .filter_map(|op| match op {
                Operation::Paste { clip, .. } => Some(clip),
                Operation::Cut { .. } => None,
            })
            .chain(&self.current_clip)
            .filter(|r| session.cached_clip(r).is_none())
            .filter(|r| {
                session
                    .clip_key(r)
                    .is_ok_and(|k| !self.failed_clips.contains(&k))
            })
            .cloned()
            .collect()
    }

    fn start_work(&mut self, input_busy: bool) {
        let Some(session) = &self.session else {
            return;
        };
        let Ok(key) = session.features_key(&SequenceId::Target) else {
            return;
        };
        let current = session.cached_features(&SequenceId::Target).is_some();
        let target_wanted = !current
            && self.failed_features.as_ref() != Some(&key)
            && self.stopped_features.as_ref() != Some(&key);
        if let Some((k, job)) = &self.jobs.extract {
            // The parameters moved on (or the source is gone): stop the stale extraction.
            // A source's gives way to the target's, whose key can change without its own
            // (the target's brush strokes).
            let stale = session.features_key(&k.sequence).ok().as_ref() != Some(k);
            if stale || (k.sequence != SequenceId::Target && target_wanted) {
                job.cancel();
            }
        }
        if target_wanted
            && self.jobs.extract.is_none()
            && !input_busy
            && self.last_change.elapsed() > SETTLE
        {
            let started = session
                .features_task(&SequenceId::Target)
                .map_err(EditorError::from)
                .and_then(|task| jobs::extract(task, self.kernels.clone(), self.repaint.clone()));
            match started {
                Ok(job) => self.jobs.extract = Some((key.clone(), job)),
                Err(e) => self.status = format!("extraction: {e}"),
            }
        }
        // Then the sources', one at a time in the same slot, unless the user stopped
        // extraction for these parameters.
        let target_settled = current || self.failed_features.as_ref() == Some(&key);
        if target_settled
            && self.stopped_features.as_ref() != Some(&key)
            && self.jobs.extract.is_none()
            && !input_busy
            && self.last_change.elapsed() > SETTLE
        {
            if let Some(seq) = self.source_wanting_features() {
                let started = session
                    .features_task(&seq)
                    .map_err(EditorError::from)
                    .and_then(|task| {
                        let key = task.key.clone();
                        jobs::extract(task, self.kernels.clone(), self.repaint.clone())
                            .map(|job| (key, job))
                    });
                match started {
                    Ok(job) => self.jobs.extract = Some(job),
                    Err(e) => {
                        self.status = format!("extraction: {e}");
                        // Not tried again at every pass for the same key.
                        if let Ok(k) = session.features_key(&seq) {
                            self.failed_source_features.push(k);
                        }
                    }
                }
            }
        }
        // One copy at a time; clips of a sequence wait for its features (else the copy
        // would extract them again beside the extraction).
        if self.jobs.copy.is_none() {
            let next = self.wanted_clips().into_iter().find(|r| match r {
                ClipRef::Features { sequence: None, .. } => current,
                ClipRef::Features {
                    sequence: Some(name),
                    ..
                } => {
                    let seq = SequenceId::Source(name.clone());
                    self.source_status(&seq) != Some(SourceStatus::Wanted)
                }
                ClipRef::File(_) => true,
            });
            if let Some(r) = next {
                let Some(session) = &self.session else {
                    return;
                };
                let started = session
                    .clip_task(&r)
                    .map_err(EditorError::from)
                    .and_then(|task| jobs::copy(task, self.kernels.clone(), self.repaint.clone()));
                match started {
                    Ok(job) => self.jobs.copy = Some(job),
                    Err(e) => {
                        self.status = format!("copy: {e}");
                        if let Ok(k) = session.clip_key(&r) {
                            self.failed_clips.push(k);
                        }
                    }
                }
            }
        }
    }

    /// The current frame's detection under the current parameters, recomputed when
    /// either changed (its geometry is kept by the session).
    fn update_current(&mut self) {
        let want = (self.t, self.doc.version);
        if self.current_for == Some(want) {
            return;
        }
        if let Some((made_for, started, job)) = &self.jobs.detect {
            let Some(r) = job.poll() else {
                if *made_for != want {
                    job.cancel();
                }
                return;
            };
            let (made_for, ms) = (*made_for, started.elapsed().as_secs_f64() * 1e3);
            self.jobs.detect = None;
            match r {
                Ok((task, Ok(d))) => {
                    if let Some(s) = &mut self.session {
                        s.store_detection(task, d.clone());
                    }
                    if made_for == want {
                        self.current = Some(d);
                        self.current_for = Some(want);
                        self.last_detect_ms = ms;
                        return;
                    }
                }
                Ok((_, Err(e))) if matches!(e.kind, ErrorKind::Cancelled) => {}
                Ok((_, Err(e))) if made_for == want => {
                    self.status = format!("detection: {e}");
                    self.current_for = Some(want);
                    return;
                }
                Ok(_) => {}
                Err(e) => self.status = e.to_string(),
            }
        }
        let Some(session) = &mut self.session else {
            return;
        };
        if self.synced != Some(self.doc.version) {
            return;
        }
        if let Some(d) = session.cached_detection(self.t) {
            self.current = Some(d);
            self.current_for = Some(want);
            return;
        }
        // The frame cache reads it first (a frame that cannot be read has no detection).
        match &self.frames {
            Some(f) if f.failure(self.t).is_some() => {
                self.current_for = Some(want);
                return;
            }
            Some(f) if f.get(self.t).is_some() => {}
            _ => return,
        }
        let started = session
            .detection_task(self.t)
            .map_err(EditorError::from)
            .and_then(|task| {
                jobs::detect(
                    task,
                    self.interactive.clone(),
                    self.kernels.clone(),
                    self.repaint.clone(),
                )
            });
        match started {
            Ok(job) => self.jobs.detect = Some((want, Instant::now(), job)),
            Err(e) => {
                self.status = format!("detection: {e}");
                self.current_for = Some(want);
            }
        }
    }

    /// The prepared project for the live preview, when everything it needs is at hand.
    fn update_prepared(&mut self) {
        let key = (self.doc.version, self.generation);
        if self.prepared.as_ref().is_some_and(|(k, _)| *k == key) {
            return;
        }
        let made = match &self.session {
            Some(s) if self.synced == Some(self.doc.version) => s.prepared_from_cache(),
            _ => None,
        };
        self.prepared = made.map(|p| (key, Arc::new(p)));
    }

    /// The edited frame shown now, made in the background once the frame is read.
    fn update_edited(&mut self) {
        let Some((pkey, prepared)) = &self.prepared else {
            return;
        };
        if self.doc.project.operations.is_empty() {
            return;
        }
        let key = (self.t, pkey.0, pkey.1);
        if self.edited.as_ref().is_some_and(|(k, _)| *k == key) || self.failed_edit == Some(key) {
            return;
        }
        if let Some((made_for, job)) = &self.jobs.edited {
            let Some(r) = job.poll() else {
                if *made_for != key {
                    job.cancel();
                }
                return;
            };
            let made_for = *made_for;
            self.jobs.edited = None;
            match r {
                Ok(Ok(f)) => self.edited = Some((made_for, Arc::new(f))),
                Ok(Err(e)) => {
                    self.status = format!("preview frame {}: {e}", made_for.0);
                    self.failed_edit = Some(made_for);
                }
                Err(e) => self.status = e.to_string(),
            }
            if made_for == key {
                return;
            }
        }
        if self.frames.as_ref().is_none_or(|f| f.get(self.t).is_none()) {
            return;
        }
        match jobs::edited(
            prepared.clone(),
            self.t,
            self.kernels.clone(),
            self.repaint.clone(),
        ) {
            Ok(job) => self.jobs.edited = Some((key, job)),
            Err(e) => self.status = e.to_string(),
        }
    }

    /// The edited frame shown now, when it is made (in the background: until then the
    /// view keeps what it showed).
    pub fn edited_frame(&self) -> Option<Arc<EditedFrame>> {
        let (pkey, _) = self.prepared.as_ref()?;
        let key = (self.t, pkey.0, pkey.1);
        self.edited
            .as_ref()
            .filter(|(k, _)| *k == key)
            .map(|(_, f)| f.clone())
    }

    /// The frame paste `k`'s preview is for and the key it is cached under.
    fn preview_key(&self, k: PasteIndex) -> Option<(usize, i64, PreviewKey)> {
        let (_, edit) = self.paste(k)?;
        let clip = self.clip_of(k)?;
        let now = self.project_frame(self.t);
        let (t, at_t) = if edit.at_frame(&clip, now).is_some() {
            (self.t, now)
        } else {
            (self.frame_of_project_frame(edit.frame), edit.frame)
        };
        Some((t, at_t, (k, t, self.doc.version, self.generation)))
    }

    /// Where paste `k` lands at the current frame (or at its first frame when it does
    /// not play now): its point on the surface, the normal it is turned to, and the
    /// target vertices its stamps move. Cached per paste, frame and edit, and made in the
    /// background (a footprint over a frame of a million vertices takes longer than a UI
    /// pass): until it is made, the last preview of the same paste is returned, on
    /// another frame (playing, scrubbing) as for a newer edit on this one (a gizmo drag);
    /// [`EditorState::paste_preview_is_current`] tells which.
    pub fn paste_preview(&mut self, k: PasteIndex) -> Option<PastePreview> {
        let (t, at_t, key) = self.preview_key(k)?;
        let last = match &self.preview {
            Some((pk, p)) if *pk == key => return p.clone(),
            Some((pk, p)) if pk.0 == k => p.clone(),
            _ => None,
        };
        // One preview job at a time: one for another frame finishes first, so playing
        // never piles up threads; the latest wanted frame starts after it.
        if self.jobs.preview.is_some() || self.preview_failed.as_ref().is_some_and(|f| f.0 == key) {
            return last;
        }
        let frame = self.source_frame(t)?;
        let edit = self.paste(k)?.1.clone();
        let clip = self.clip_of(k)?;
        match jobs::paste_preview(
            frame,
            clip,
            edit,
            t,
            at_t,
            self.kernels.clone(),
            self.repaint.clone(),
        ) {
            Ok(job) => self.jobs.preview = Some((key, job)),
            Err(e) => self.status = e.to_string(),
        }
        last
    }

    /// Whether what [`EditorState::paste_preview`] returns for paste `k` was made for the
    /// paste as it is now, on the frame it is shown on (else it is an earlier one, shown
    /// while this one is made).
    pub fn paste_preview_is_current(&self, k: PasteIndex) -> bool {
        let Some((_, _, key)) = self.preview_key(k) else {
            return false;
        };
        self.preview.as_ref().is_some_and(|(pk, _)| *pk == key)
    }

    /// Stores the paste preview job's result once it is done.
    fn take_preview(&mut self) {
        let Some((made_for, job)) = &self.jobs.preview else {
            return;
        };
        let Some(r) = job.poll() else {
            return;
        };
        let made_for = *made_for;
        self.jobs.preview = None;
        // A failure is said once; the last preview stays, and the same placement is not
        // tried again at every pass.
        let why = match r {
            Ok(Ok(p)) => {
                self.preview = Some((made_for, p));
                return;
            }
            Ok(Err(e)) => e.to_string(),
            Err(e) => e.to_string(),
        };
        // Numbered as the paste list and the timeline show them.
        let (k, t) = (made_for.0 .0 + 1, self.project_frame(made_for.1));
        self.status = format!("paste {k} on frame {t}: {why}");
        self.preview_failed = Some((made_for, why));
    }

    /// Why paste `k` cannot be placed at the current frame (as it is now), when its
    /// placement failed: the view keeps the paste's last placement, which
    /// [`EditorState::paste_preview_is_current`] says is not current. Only the latest
    /// failure is kept: another paste's failure replaces it, and this one is tried again
    /// when it is selected again.
    pub fn paste_preview_failure(&self, k: PasteIndex) -> Option<&str> {
        let (_, _, key) = self.preview_key(k)?;
        let (failed, why) = self.preview_failed.as_ref()?;
        (*failed == key).then_some(why.as_str())
    }

    /// Whether a paste preview is being made.
    pub fn preview_pending(&self) -> bool {
        self.jobs.preview.is_some()
    }
}
