//! Long work off the UI thread: each job runs one task of the edit session (or reads the
//! target's frames) on its own thread with progress and a cancel flag, and hands back one
//! result that the UI thread stores into the session.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver, TryRecvError};
use std::sync::Arc;

use glam::Vec3;
use stf_core::clip::FeatureClip;
use stf_core::edit::ClipEdit;
use stf_core::extract::{FeatureSet, FrameSource};
use stf_core::frame_cache::CachedFrame;
use stf_core::kernels::Kernels;
use stf_core::project::{PreparedProject, SequenceSpec};
use stf_core::session::{
    ClipTask, DetectionTask, ExportTask, FeaturesTask, FrameDetection, SharedSource,
};
use stf_core::Run;

use super::error::{EditorError, EditorResult};
use super::state::{EditedFrame, PastePreview};

/// Asks the window for another frame (a job's progress or result is ready).
pub type Repaint = Arc<dyn Fn() + Send + Sync>;

/// One piece of background work with progress, a cancel flag and one result.
pub struct Job<T> {
    pub label: String,
    done: Arc<AtomicUsize>,
    pub total: usize,
    cancel: Arc<AtomicBool>,
    result: Receiver<T>,
}

impl<T: Send + 'static> Job<T> {
    fn spawn(
        label: String,
        total: usize,
        kernels: Arc<dyn Kernels>,
        repaint: Repaint,
        work: impl FnOnce(&Run) -> T + Send + 'static,
    ) -> EditorResult<Self> {
        let done = Arc::new(AtomicUsize::new(0));
        let cancel = Arc::new(AtomicBool::new(false));
        let (tx, rx) = channel();
        let (d, c) = (done.clone(), cancel.clone());
        std::thread::Builder::new()
            .name(format!("stf-editor: {label}"))
            .spawn(move || {
                let progress = || {
                    d.fetch_add(1, Ordering::Relaxed);
                    repaint();
                };
                let run = Run::on(kernels.as_ref())
                    .with_progress(&progress)
                    .cancelled_by(&c);
                let r = work(&run);
                let _ = tx.send(r);
                repaint();
            })
            .map_err(|e| EditorError::Job {
                job: label.clone(),
                reason: format!("cannot start a thread: {e}"),
            })?;
        Ok(Self {
            label,
            done,
            total,
            cancel,
            result: rx,
        })
    }
}

impl<T> Job<T> {
    /// How far it got, in [0, 1].
    pub fn fraction(&self) -> f32 {
        if self.total == 0 {
            0.0
        } else {
            (self.done.load(Ordering::Relaxed) as f32 / self.total as f32).min(1.0)
        }
    }

    /// Asks it to stop at its next frame (its result is then `ErrorKind::Cancelled`).
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Its result once it is done; `Some(Err)` when its thread ended without one.
    pub fn poll(&self) -> Option<EditorResult<T>> {
        match self.result.try_recv() {
            Ok(r) => Some(Ok(r)),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => Some(Err(EditorError::Job {
                job: self.label.clone(),
                reason: "it stopped without a result".into(),
            })),
        }
    }
}

/// Opens the frames of `spec` (relative paths against `base`): lists the files (a USD
/// file is read whole and its structure parsed); the frames themselves are read by the
/// editor's frame cache.
pub fn load(
    spec: &SequenceSpec,
    base: &std::path::Path,
    kernels: Arc<dyn Kernels>,
    repaint: Repaint,
) -> EditorResult<Job<stf_core::Result<SharedSource>>> {
    let (spec, base) = (spec.clone(), base.to_path_buf());
    let name = spec.name();
    Job::spawn(format!("opening {name}"), 0, kernels, repaint, move |_| {
        let source: SharedSource = Arc::from(spec.open(&base)?);
        if source.frame_count() == 0 {
            return Err(stf_core::Error::invalid_parameter(format!(
                "{name}: no frames"
            )));
        }
        Ok(source)
    })
}

/// The detection of one target frame, on the editor's interactive threads (so that it
/// never queues behind a background extraction).
pub fn detect(
    task: DetectionTask,
    pool: Option<Arc<rayon::ThreadPool>>,
    kernels: Arc<dyn Kernels>,
    repaint: Repaint,
) -> EditorResult<Job<(DetectionTask, stf_core::Result<Arc<FrameDetection>>)>> {
    Job::spawn("detecting".into(), 0, kernels, repaint, move |run| {
        let r = match &pool {
            Some(p) => p.install(|| task.run(run)),
            None => task.run(run),
        };
        (task, r)
    })
}

/// Edited frame `t` of `prepared` with its normals, for the view.
pub fn edited(
    prepared: Arc<PreparedProject>,
    t: usize,
    kernels: Arc<dyn Kernels>,
    repaint: Repaint,
) -> EditorResult<Job<stf_core::Result<EditedFrame>>> {
    Job::spawn(
        format!("editing frame {t}"),
        0,
        kernels,
        repaint,
        move |_| {
            let (m, _) = prepared.load(t)?;
            let vt = stf_core::mesh::VertexTriangles::build(&m);
            let normals = stf_core::mesh::measures::vertex_normals(&m, &vt);
            Ok(EditedFrame {
                mesh: Arc::new(m),
                normals,
            })
        },
    )
}

/// Where paste `edit` of `clip` lands on `frame` (target frame `t`, project frame `at_t`):
/// [`EditorState::paste_preview`](super::state::EditorState::paste_preview) made off the
/// UI thread. `Ok(None)` when the clip does not play then; an error when it cannot be
/// placed there (e.g. no target surface near enough to an aligned paste's point).
pub fn paste_preview(
    frame: Arc<CachedFrame>,
    clip: Arc<FeatureClip>,
    edit: ClipEdit,
    t: usize,
    at_t: i64,
    kernels: Arc<dyn Kernels>,
    repaint: Repaint,
) -> EditorResult<Job<stf_core::Result<Option<PastePreview>>>> {
    Job::spawn(
        format!("placing a paste on frame {t}"),
        0,
        kernels,
        repaint,
        move |_| place_paste(&frame, &clip, &edit, t, at_t),
    )
}

/// Where paste `edit` of `clip` lands on `frame`, now (see [`paste_preview`]).
pub fn place_paste(
    frame: &CachedFrame,
    clip: &FeatureClip,
    edit: &ClipEdit,
    t: usize,
    at_t: i64,
) -> stf_core::Result<Option<PastePreview>> {
    let mesh = &frame.mesh;
    let Some((placement, footprint)) = stf_core::edit::paste_preview(mesh, clip, edit, at_t)?
    else {
        return Ok(None);
    };
    let user = stf_core::edit::clip_edit::rotation_from_deg(edit.rotate_deg);
    let turn = placement.rotation * user.inverse();
    Ok(Some(PastePreview {
        t,
        at: placement.at,
        turn,
        normal: turn * clip.base().map_or(Vec3::Z, |b| b.normal),
        footprint: footprint
            .iter()
            .step_by((footprint.len() / 3000).max(1))
            .filter_map(|&v| mesh.positions.get(v as usize).copied())
            .collect(),
    }))
}

/// The features of a sequence, on half the cores (at least one thread): the other half
/// stays with the view, the current frame's detection and the frame cache's reader, and
/// the frames in flight (a few hundred MB each at a million vertices) stay few.
pub fn extract(
    task: FeaturesTask,
    kernels: Arc<dyn Kernels>,
    repaint: Repaint,
) -> EditorResult<Job<stf_core::Result<FeatureSet>>> {
    // One pool for the process, built with the first extraction: a parameter change starts
    // a new extraction, and building threads for each cost milliseconds every time.
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    let pool = POOL.get_or_init(|| {
        let threads = std::thread::available_parallelism().map_or(1, |n| (n.get() / 2).max(1));
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("stf-editor extraction {i}"))
            .build()
            .ok()
    });
    Job::spawn(
        "extracting features".into(),
        task.frame_count(),
        kernels,
        repaint,
        move |run| match pool {
            Some(p) => p.install(|| task.run(run)),
            None => task.run(run),
        },
    )
}

/// The result of a copy: the task (its key) and the clip with the features it extracted.
pub type Copied = (
    ClipTask,
    stf_core::Result<(FeatureClip, Option<FeatureSet>)>,
);

/// A clip.
pub fn copy(
    task: ClipTask,
    kernels: Arc<dyn Kernels>,
    repaint: Repaint,
) -> EditorResult<Job<Copied>> {
    Job::spawn("copying the clip".into(), 0, kernels, repaint, move |run| {
        let r = task.run(run);
        (task, r)
    })
}

/// The edited frames, written as `stf apply` writes them (the same [`ExportTask::run`]).
pub fn export(
    task: ExportTask,
    kernels: Arc<dyn Kernels>,
    repaint: Repaint,
) -> EditorResult<Job<stf_core::Result<Vec<PathBuf>>>> {
    Job::spawn(
        format!("exporting to {}", task.output().dir.display()),
        task.frame_count(),
        kernels,
        repaint,
        move |run| task.run(run),
    )
}
