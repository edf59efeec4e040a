//! One edit session: a project, its sequences and kernels, and everything derived from
//! them, computed when first required and kept until what it depends on changes (the
//! require/ensure style of geometry-central). `stf cut`, `stf paste` and `stf apply` run
//! one-operation or many-operation projects through it, and the editor is UI over it, so
//! both write the same frames by the same code (ARCHITECTURE.md D15).
//!
//! Derived quantities and what they depend on:
//!
//! - the features of a sequence: the sequence, the extraction parameters and its brush
//!   strokes ([`FeaturesKey`]);
//! - a clip: its [`ClipRef`] and, for features copied from a sequence, that sequence's
//!   features key ([`ClipKey`]);
//! - the prepared project: the project's operations with those clips and the target's
//!   features (cheap to assemble from the caches);
//! - edited frames: the prepared project, frame by frame.
//!
//! Keys are typed values compared for equality (no strings built from them), and each
//! cache keeps its [`CACHE_ENTRIES`] most recent entries. Long work takes a [`Run`]:
//! progress, cancel, kernels. For work off the caller's thread (the editor), each
//! quantity has a task value ([`FeaturesTask`], [`ClipTask`]) that holds only shared
//! frames and plain data, runs anywhere, and whose result is stored back with
//! [`EditSession::store_features`] or [`EditSession::store_clip`].
//!
//! # Example: what `stf apply` does
//!
//! ```
//! use stf_core::io::MeshFormat;
//! use stf_core::project::{ClipRef, Operation, Procedural, Project, SequenceSpec};
//! use stf_core::session::{EditSession, FramesOutput, SequenceId};
//! use stf_core::Run;
//!
//! // The built-in splash as the target: 10 frames.
//! let target = SequenceSpec::generated(Procedural::Drop { frames: 10, cell: 0.025 });
//! let mut session = EditSession::open(Project::on_target(target), std::path::Path::new("."))?;
//! // Its features (extracted once, then cached under their parameters).
//! let set = session.features(&SequenceId::Target, &Run::default())?;
//! let ball = set.features.iter().find(|f| f.start() == 0 && f.frames[0].closed).unwrap();
//! // Cut the ball and paste it back two frames later: a project of two operations.
//! let mut project = session.project().clone();
//! let clip = ClipRef::Features { sequence: None, features: vec![ball.id], stamp: Default::default() };
//! project.operations = vec![
//!     Operation::Cut { features: vec![ball.id] },
//!     Operation::Paste { clip, edit: Box::new(stf_core::edit::ClipEdit { frame: 2, ..Default::default() }) },
//! ];
//! session.set_project(project)?;
//! let out = std::env::temp_dir().join(format!("stf-session-doc-{}", std::process::id()));
//! let written = session.write_frames(
//!     FramesOutput::new(&out, MeshFormat::Ply),
//!     &[],
//!     &Run::default(),
//!     &|_stage| {},
//! )?;
//! assert_eq!(written.len(), 10);
//! # std::fs::remove_dir_all(&out).ok();
//! # Ok::<(), stf_core::Error>(())
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::clip::FeatureClip;
use crate::detect::{detect, Detection, FrameGeometry, PaintStroke};
use crate::error::{Error, Result};
use crate::extract::{extract, ExtractParams, FeatureSet, FrameSource};
pub use crate::io::output::FramesOutput;
use crate::io::output::{check_output, prepare_output, write_frames, FrameNaming, Inputs};
use crate::kernels::Run;
use crate::project::{ClipRef, Operation, PreparedProject, Project, SequenceSpec};
use crate::TriMesh;

/// Frames shared between the session and work on other threads.
pub type SharedSource = Arc<dyn FrameSource + Send + Sync>;

/// How many entries each cache keeps.
pub const CACHE_ENTRIES: usize = 8;
/// Detections kept, all of one target frame (a parameter change and its undo); with
/// them that frame's geometry, the only one kept, since at a million vertices a frame and
/// its geometry hold about 175 MB.
pub const FRAME_ENTRIES: usize = 2;

/// Which sequence of a project.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SequenceId {
    /// The sequence being edited.
    Target,
    /// The source sequence of this name in [`Project::sources`].
    Source(String),
}

/// Everything a feature set depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct FeaturesKey {
    /// Which sequence of the project.
    pub sequence: SequenceId,
    /// The sequence's specification (a changed path, range or weld changes its frames).
    pub spec: SequenceSpec,
    /// The project's extraction parameters.
    pub params: ExtractParams,
    /// The brush strokes on the sequence: for the target, the project's then the target
    /// specification's; for a source, its specification's.
    pub paint: Vec<PaintStroke>,
}

/// Everything a clip depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipKey {
    /// The clip as the project names it.
    pub clip: ClipRef,
    /// For features copied from a sequence: that sequence's features.
    pub features: Option<FeaturesKey>,
}

/// A bounded cache of the most recent values under typed keys.
#[derive(Debug)]
struct Cache<K, V> {
    entries: Vec<(K, Arc<V>)>,
    capacity: usize,
}

impl<K: PartialEq, V> Default for Cache<K, V> {
    fn default() -> Self {
        Self::holding(CACHE_ENTRIES)
    }
}

impl<K: PartialEq, V> Cache<K, V> {
    fn holding(capacity: usize) -> Self {
        Self {
            entries: Vec::new(),
            capacity,
        }
    }

    /// The value under `k`, leaving the order of use alone.
    fn peek(&self, k: &K) -> Option<Arc<V>> {
        self.entries
            .iter()
            .find(|(x, _)| x == k)
            .map(|(_, v)| v.clone())
    }

    /// The value under `k`, now the most recently used.
    fn get(&mut self, k: &K) -> Option<Arc<V>> {
        let i = self.entries.iter().position(|(x, _)| x == k)?;
        let e = self.entries.remove(i);
        let v = e.1.clone();
        self.entries.push(e);
        Some(v)
    }

    fn put(&mut self, k: K, v: Arc<V>) {
        self.entries.retain(|(x, _)| x != &k);
        if self.entries.len() >= self.capacity {
            self.entries.remove(0);
        }
        self.entries.push((k, v));
    }
}

/// Extracting the features of one sequence, ready to run on any thread.
pub struct FeaturesTask {
    /// What the result depends on: the key to store it under.
    pub key: FeaturesKey,
    source: SharedSource,
    name: String,
}

impl FeaturesTask {
    /// The extraction, with `run`'s kernels and progress (its brush strokes are the key's).
    pub fn run(&self, run: &Run) -> Result<FeatureSet> {
        extract(
            self.source.as_ref(),
            &self.name,
            &self.key.params,
            &run.painted(&self.key.paint),
        )
    }

    /// Frames `range` (indices) of the extraction, as one chunk of a farm job
    /// ([`crate::partial`]).
    pub fn run_partial(
        &self,
        range: std::ops::Range<usize>,
        run: &Run,
    ) -> Result<crate::partial::PartialExtraction> {
        crate::partial::extract_partial(
            self.source.as_ref(),
            &self.name,
            range,
            &self.key.params,
            &self.key.paint,
            run,
        )
    }

    /// The frames it reads.
    pub fn frame_count(&self) -> usize {
        self.source.frame_count()
    }
}

/// Detecting one target frame, ready to run on any thread.
pub struct DetectionTask {
    /// What the result depends on.
    pub key: DetectionKey,
    frame: Option<Arc<TargetFrame>>,
    target: SharedSource,
}

impl DetectionTask {
    /// The detection, with `run`'s kernels (its brush strokes are the key's); the frame
    /// is read and its geometry built first when they are not kept.
    pub fn run(&self, run: &Run) -> Result<Arc<FrameDetection>> {
        let t = self.key.t;
        let frame = match &self.frame {
            Some(f) => f.clone(),
            None => {
                run.check()?;
                let (mesh, _) = self.target.load(t)?;
                let geometry = FrameGeometry::build(&mesh);
                Arc::new(TargetFrame { mesh, geometry })
            }
        };
        let detection = detect(
            &frame.mesh,
            &frame.geometry,
            t,
            &self.key.features.params.detect,
            &run.painted(&self.key.features.paint),
        )?;
        Ok(Arc::new(FrameDetection {
            t,
            frame,
            detection,
        }))
    }
}

/// Copying one clip, ready to run on any thread: its features extracted first when they
/// are not known yet.
pub struct ClipTask {
    /// What the result depends on: the key to store it under.
    pub key: ClipKey,
    kind: ClipWork,
}

enum ClipWork {
    /// Read from a file.
    File(PathBuf),
    /// Copied from a sequence's features (`None`: extract them first).
    Features {
        source: SharedSource,
        features: Option<Arc<FeatureSet>>,
        extraction: Option<Box<FeaturesTask>>,
    },
}

impl ClipTask {
    /// The clip, and the features it extracted on the way (to store too).
    pub fn run(&self, run: &Run) -> Result<(FeatureClip, Option<FeatureSet>)> {
        match &self.kind {
            ClipWork::File(path) => Ok((FeatureClip::read(path)?, None)),
            ClipWork::Features {
                source,
                features,
                extraction,
            } => {
                let (set, fresh) = match (features, extraction) {
                    (Some(set), _) => (set.clone(), None),
                    (None, Some(task)) => {
                        let set = Arc::new(task.run(run)?);
                        (set.clone(), Some(set))
                    }
                    (None, None) => {
                        return Err(Error::invalid_parameter("a clip task without features"))
                    }
                };
                let ClipRef::Features {
                    features: ids,
                    stamp,
                    ..
                } = &self.key.clip
                else {
                    return Err(Error::invalid_parameter("a feature clip task of a file"));
                };
                let chosen = ids
                    .iter()
                    .map(|&id| set.position_of(id).map(|i| &set.features[i]))
                    .collect::<Result<Vec<_>>>()?;
                let clip = FeatureClip::from_features(
                    &chosen,
                    &set.source.0,
                    set.characteristic_length,
                    stamp,
                    run.kernels,
                    |t| {
                        run.check()?;
                        let (m, _) = source.load(t)?;
                        // Features read from a file made for another sequence are refused.
                        set.check_frame(t, &m)
                            .map_err(|e| e.with_frame(source.frame_number(t)))?;
                        (run.progress)();
                        Ok(m)
                    },
                )?;
                Ok((clip, fresh.map(|s| (*s).clone())))
            }
        }
    }
}

/// A project being edited, with its sequences open and its derived quantities cached.
pub struct EditSession {
    project: Project,
    base: PathBuf,
    target: SharedSource,
    sources: BTreeMap<String, (SequenceSpec, SharedSource)>,
    features: Cache<FeaturesKey, FeatureSet>,
    clips: Cache<ClipKey, FeatureClip>,
    /// Target frames with their geometry, by frame (cleared with the target).
    geometry: Cache<usize, TargetFrame>,
    detections: Cache<DetectionKey, FrameDetection>,
}

/// Everything the detection of one target frame depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectionKey {
    /// The target frame (0-based).
    pub t: usize,
    /// The target's features key (its specification, parameters and brush strokes).
    pub features: FeaturesKey,
}

/// One unedited target frame and its geometry (normals, cotangent weights).
pub struct TargetFrame {
    /// The frame as read.
    pub mesh: TriMesh,
    /// Its Laplacian, normals and closed stars, kept across parameter changes.
    pub geometry: FrameGeometry,
}

/// One target frame and its detection (§4.1) under the current parameters.
pub struct FrameDetection {
    /// The target frame (0-based).
    pub t: usize,
    /// The frame and its geometry.
    pub frame: Arc<TargetFrame>,
    /// Curvature, diffused curvature and the region `R^t` after morphology and painting.
    pub detection: Detection,
}

impl EditSession {
    /// Opens `project`, whose relative paths are relative to `base`.
    pub fn open(project: Project, base: &Path) -> Result<Self> {
        project.validate()?;
        let target: SharedSource = Arc::from(project.target.open(base)?);
        Self::with_target(project, target, base)
    }

    /// As [`Self::open`] with the target's frames given (held in memory, say).
    pub fn with_target(project: Project, target: SharedSource, base: &Path) -> Result<Self> {
        project.validate()?;
        let mut s = Self {
            project,
            base: base.to_path_buf(),
            target,
            sources: BTreeMap::new(),
            features: Cache::default(),
            clips: Cache::default(),
            geometry: Cache::holding(1),
            detections: Cache::holding(FRAME_ENTRIES),
        };
        s.open_sources()?;
        Ok(s)
    }

    /// (Re)opens the sources whose specifications changed; drops those removed.
    fn open_sources(&mut self) -> Result<()> {
        let wanted = self.project.sources.clone();
        self.sources
            .retain(|name, (spec, _)| wanted.get(name) == Some(spec));
        for (name, spec) in wanted {
            if !self.sources.contains_key(&name) {
                let s: SharedSource = Arc::from(
                    spec.open(&self.base)
                        .map_err(|e| Error::invalid_parameter(format!("source '{name}': {e}")))?,
                );
                self.sources.insert(name, (spec, s));
            }
        }
        Ok(())
    }

    /// Takes `source`, opened from `spec`, as the source `name` of a project about to
    /// name it ([`Self::set_project`] keeps it then instead of opening it again; it is
    /// dropped at the next project that does not name it).
    pub fn adopt_source(&mut self, name: String, spec: SequenceSpec, source: SharedSource) {
        self.sources.insert(name, (spec, source));
    }

    /// The project being edited.
    pub fn project(&self) -> &Project {
        &self.project
    }

    /// The directory the project's relative paths are relative to.
    pub fn base(&self) -> &Path {
        &self.base
    }

    /// The target's frames (unedited).
    pub fn target(&self) -> &SharedSource {
        &self.target
    }

    /// Replaces the project; the caches stay, their keys decide what still holds. The
    /// target is reopened when its specification changed.
    pub fn set_project(&mut self, project: Project) -> Result<()> {
        project.validate()?;
        let retarget = project.target != self.project.target;
        let old = std::mem::replace(&mut self.project, project);
        if retarget {
            match self.project.target.open(&self.base) {
                Ok(t) => {
                    self.target = Arc::from(t);
                    self.forget_target_frames();
                }
                Err(e) => {
                    self.project = old;
                    return Err(e);
                }
            }
        }
        self.open_sources()
    }

    /// Replaces the target's frames (the editor's in-memory frames for a new sequence).
    pub fn set_target(&mut self, project: Project, target: SharedSource) -> Result<()> {
        project.validate()?;
        self.project = project;
        self.target = target;
        self.forget_target_frames();
        self.open_sources()
    }

    fn forget_target_frames(&mut self) {
        self.geometry = Cache::holding(1);
        self.detections = Cache::holding(FRAME_ENTRIES);
    }

    /// The detection of target frame `t` under the current parameters and brush strokes:
    /// cached, or computed now with `run`'s kernels (the frame's geometry is kept, so a
    /// parameter change only detects again).
    pub fn detection(&mut self, t: usize, run: &Run) -> Result<Arc<FrameDetection>> {
        if let Some(d) = self.cached_detection(t) {
            return Ok(d);
        }
        let task = self.detection_task(t)?;
        let d = task.run(run)?;
        self.store_detection(task, d.clone());
        Ok(d)
    }

    /// The detection of frame `t` under the current parameters, if it is known.
    pub fn cached_detection(&mut self, t: usize) -> Option<Arc<FrameDetection>> {
        let key = DetectionKey {
            t,
            features: self.features_key(&SequenceId::Target).ok()?,
        };
        self.detections.get(&key)
    }

    /// The detection of frame `t`, to run anywhere (with the frame's geometry when it is
    /// kept).
    pub fn detection_task(&self, t: usize) -> Result<DetectionTask> {
        Ok(DetectionTask {
            key: DetectionKey {
                t,
                features: self.features_key(&SequenceId::Target)?,
            },
            frame: self.geometry.peek(&t),
            target: self.target.clone(),
        })
    }

    /// Stores what a [`DetectionTask`] found, and the frame's geometry.
    pub fn store_detection(&mut self, task: DetectionTask, d: Arc<FrameDetection>) {
        self.detections.entries.retain(|(k, _)| k.t == d.t);
        self.geometry.put(d.t, d.frame.clone());
        self.detections.put(task.key, d);
    }

    fn source(&self, seq: &SequenceId) -> Result<(SequenceSpec, SharedSource)> {
        match seq {
            SequenceId::Target => Ok((self.project.target.clone(), self.target.clone())),
            SequenceId::Source(name) => self
                .sources
                .get(name)
                .cloned()
                .ok_or_else(|| Error::invalid_parameter(format!("no source named '{name}'"))),
        }
    }

    /// What the features of `seq` depend on now.
    pub fn features_key(&self, seq: &SequenceId) -> Result<FeaturesKey> {
        let (spec, source) = self.source(seq)?;
        let strokes: Vec<&PaintStroke> = match seq {
            SequenceId::Target => self
                .project
                .paint
                .iter()
                .chain(&self.project.target.paint)
                .collect(),
            SequenceId::Source(_) => spec.paint.iter().collect(),
        };
        // Strokes name frames by number (version 2); detection counts frames from 0.
        let first = if self.project.names_frames_by_number() {
            source.frame_number(0)
        } else {
            0
        };
        let paint = strokes
            .into_iter()
            .filter_map(|s| {
                let t = usize::try_from(s.frame as i64 - first).ok()?;
                Some(PaintStroke { frame: t, ..*s })
            })
            .collect();
        Ok(FeaturesKey {
            sequence: seq.clone(),
            spec,
            params: self.project.extract.clone(),
            paint,
        })
    }

    /// The features of `seq` if they are known for the current parameters.
    pub fn cached_features(&self, seq: &SequenceId) -> Option<Arc<FeatureSet>> {
        let key = self.features_key(seq).ok()?;
        self.features.peek(&key)
    }

    /// The extraction of `seq`'s features, to run anywhere.
    pub fn features_task(&self, seq: &SequenceId) -> Result<FeaturesTask> {
        let (spec, source) = self.source(seq)?;
        Ok(FeaturesTask {
            key: self.features_key(seq)?,
            source,
            name: spec.name(),
        })
    }

    /// Stores features computed by a [`FeaturesTask`] (or read from a `.stfx` file made for
    /// the sequence with these parameters).
    pub fn store_features(&mut self, key: FeaturesKey, set: Arc<FeatureSet>) {
        self.features.put(key, set);
    }

    /// The features of `seq`: cached, or extracted now with `run`.
    pub fn features(&mut self, seq: &SequenceId, run: &Run) -> Result<Arc<FeatureSet>> {
        if let Some(f) = self.features.get(&self.features_key(seq)?) {
            return Ok(f);
        }
        let task = self.features_task(seq)?;
        let set = Arc::new(task.run(run)?);
        self.store_features(task.key, set.clone());
        Ok(set)
    }

    /// What a clip depends on now.
    pub fn clip_key(&self, clip: &ClipRef) -> Result<ClipKey> {
        let features = match clip {
            ClipRef::File(_) => None,
            ClipRef::Features { sequence, .. } => Some(self.features_key(&sequence_of(sequence))?),
        };
        Ok(ClipKey {
            clip: clip.clone(),
            features,
        })
    }

    /// The clip `clip` names, if it is known.
    pub fn cached_clip(&self, clip: &ClipRef) -> Option<Arc<FeatureClip>> {
        let key = self.clip_key(clip).ok()?;
        self.clips.peek(&key)
    }

    /// Copying the clip `clip` names, to run anywhere.
    pub fn clip_task(&self, clip: &ClipRef) -> Result<ClipTask> {
        let key = self.clip_key(clip)?;
        let kind = match clip {
            ClipRef::File(path) => ClipWork::File(if path.is_absolute() {
                path.clone()
            } else {
                self.base.join(path)
            }),
            ClipRef::Features { sequence, .. } => {
                let seq = sequence_of(sequence);
                let (_, source) = self.source(&seq)?;
                let features = self.cached_features(&seq);
                let extraction = match features {
                    Some(_) => None,
                    None => Some(Box::new(self.features_task(&seq)?)),
                };
                ClipWork::Features {
                    source,
                    features,
                    extraction,
                }
            }
        };
        Ok(ClipTask { key, kind })
    }

    /// Stores a clip computed by a [`ClipTask`] (and the features it extracted).
    pub fn store_clip(
        &mut self,
        task: &ClipTask,
        clip: Arc<FeatureClip>,
        features: Option<FeatureSet>,
    ) {
        if let (Some(set), Some(fk)) = (features, &task.key.features) {
            self.store_features(fk.clone(), Arc::new(set));
        }
        self.clips.put(task.key.clone(), clip);
    }

    /// The clip `clip` names: cached, or copied now with `run`.
    pub fn clip(&mut self, clip: &ClipRef, run: &Run) -> Result<Arc<FeatureClip>> {
        if let Some(c) = self.clips.get(&self.clip_key(clip)?) {
            return Ok(c);
        }
        let task = self.clip_task(clip)?;
        let (c, set) = task.run(run)?;
        let c = Arc::new(c);
        self.store_clip(&task, c.clone(), set);
        Ok(c)
    }

    /// Whether the target's features are needed (a cut, or a clip of the target).
    pub fn needs_target_features(&self) -> bool {
        self.project.operations.iter().any(|op| match op {
            Operation::Cut { .. } => true,
            Operation::Paste { clip, .. } => {
                matches!(clip, ClipRef::Features { sequence: None, .. })
            }
        })
    }

    /// The project ready to make edited frames, from the caches where they hold and with
    /// `run` where they do not; `stage` names each long step before it starts.
    pub fn prepare(&mut self, run: &Run, stage: &dyn Fn(&str)) -> Result<PreparedProject> {
        let target_features = if self.needs_target_features() {
            if self.cached_features(&SequenceId::Target).is_none() {
                stage("extracting the target's features");
            }
            Some(self.features(&SequenceId::Target, run)?)
        } else {
            None
        };
        let refs = self.project.pasted_clips();
        let mut clips = Vec::with_capacity(refs.len());
        for r in &refs {
            if self.cached_clip(r).is_none() {
                match r {
                    ClipRef::Features {
                        sequence: Some(name),
                        ..
                    } if self
                        .cached_features(&SequenceId::Source(name.clone()))
                        .is_none() =>
                    {
                        stage(&format!("extracting the features of '{name}'"))
                    }
                    ClipRef::Features { .. } => stage("copying the clip"),
                    ClipRef::File(_) => {}
                }
            }
            clips.push(self.clip(r, run)?);
        }
        self.assemble(target_features, clips)
    }

    /// The prepared project from what the caches hold now, or `None` when something it
    /// needs is not computed yet (the editor's preview while work runs in the background).
    pub fn prepared_from_cache(&self) -> Option<PreparedProject> {
        let target_features = if self.needs_target_features() {
            Some(self.cached_features(&SequenceId::Target)?)
        } else {
            None
        };
        let refs = self.project.pasted_clips();
        let clips = refs
            .iter()
            .map(|r| self.cached_clip(r))
            .collect::<Option<Vec<_>>>()?;
        self.assemble(target_features, clips).ok()
    }

    fn assemble(
        &self,
        target_features: Option<Arc<FeatureSet>>,
        clips: Vec<Arc<FeatureClip>>,
    ) -> Result<PreparedProject> {
        PreparedProject::from_parts(
            self.project.clone(),
            self.target.clone(),
            target_features,
            clips,
        )
    }

    /// Every file the project reads (outputs must not be any of them).
    pub fn inputs(&self) -> Result<Inputs> {
        Ok(Inputs::new(self.project.input_files(&self.base)?))
    }

    /// Writing `prepared`'s frames to `output`, checked now against the output policy
    /// ([`crate::io::output`]: never over an input nor `extra_inputs`, a new directory
    /// unless `force`) and runnable on any thread. The editor's export and
    /// [`Self::write_frames`] both end in [`ExportTask::run`].
    pub fn export_task(
        &self,
        prepared: PreparedProject,
        output: FramesOutput,
        extra_inputs: &[&Path],
    ) -> Result<ExportTask> {
        let inputs = self.inputs_with(extra_inputs)?;
        check_output(&output, &inputs)?;
        Ok(ExportTask {
            prepared,
            output,
            inputs,
        })
    }

    /// Refuses `output` now, before any work, when the output policy forbids it.
    pub fn check_output(&self, output: &FramesOutput, extra_inputs: &[&Path]) -> Result<()> {
        check_output(output, &self.inputs_with(extra_inputs)?)
    }

    fn inputs_with(&self, extra_inputs: &[&Path]) -> Result<Inputs> {
        let mut inputs = self.inputs()?;
        for p in extra_inputs {
            inputs.add(p);
        }
        Ok(inputs)
    }

    /// Prepares the project and writes every edited frame to `output`; the output is
    /// refused before any work is done when the policy forbids it. Returns the files
    /// written.
    pub fn write_frames(
        &mut self,
        output: FramesOutput,
        extra_inputs: &[&Path],
        run: &Run,
        stage: &dyn Fn(&str),
    ) -> Result<Vec<PathBuf>> {
        self.check_output(&output, extra_inputs)?;
        let prepared = self.prepare(run, stage)?;
        let task = self.export_task(prepared, output, extra_inputs)?;
        stage("writing");
        task.run(run)
    }
}

/// Writing a prepared project's frames, ready to run on any thread.
pub struct ExportTask {
    prepared: PreparedProject,
    output: FramesOutput,
    inputs: Inputs,
}

impl ExportTask {
    /// The frames it writes.
    pub fn frame_count(&self) -> usize {
        self.prepared.frame_count()
    }

    /// Where and how it writes.
    pub fn output(&self) -> &FramesOutput {
        &self.output
    }

    /// Creates the directory and writes the frames, one progress tick each; a cancelled
    /// run stops between frames. Returns the files written.
    pub fn run(&self, run: &Run) -> Result<Vec<PathBuf>> {
        prepare_output(&self.output, &self.inputs)?;
        let cancellable = Cancellable {
            inner: &self.prepared,
            run,
        };
        write_frames(&cancellable, &self.output, run.progress)
    }
}

/// A frame source that stops between frames when its run is cancelled.
struct Cancellable<'a> {
    inner: &'a PreparedProject,
    run: &'a Run<'a>,
}

impl FrameSource for Cancellable<'_> {
    fn frame_count(&self) -> usize {
        self.inner.frame_count()
    }
    fn load(&self, t: usize) -> Result<(crate::TriMesh, crate::mesh::Repairs)> {
        self.run.check()?;
        self.inner.load(t)
    }
    fn load_attributed(
        &self,
        t: usize,
    ) -> Result<(
        crate::TriMesh,
        crate::mesh::Repairs,
        crate::mesh::attributes::VertexAttributes,
    )> {
        self.run.check()?;
        self.inner.load_attributed(t)
    }
    fn frame_number(&self, t: usize) -> i64 {
        self.inner.frame_number(t)
    }
    fn naming(&self) -> Option<FrameNaming> {
        self.inner.naming()
    }
    fn unchanged_file(&self, t: usize) -> Option<(PathBuf, crate::io::MeshKind)> {
        self.inner.unchanged_file(t)
    }
}

fn sequence_of(name: &Option<String>) -> SequenceId {
    match name {
        Some(n) => SequenceId::Source(n.clone()),
        None => SequenceId::Target,
    }
}
